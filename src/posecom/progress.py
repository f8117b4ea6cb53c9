"""Progress of a long step: a rich progress bar on a terminal, plain lines otherwise.

The lines a command prints (one per wrap, per bench run, per report step) are the same either
way; on a terminal they scroll above a live bar with the count and the elapsed time, and in a
pipe, a log or a test nothing but the lines is written.
"""

import sys


class Progress:
    """Counted steps with a message each.

    Parameters
    ----------
    label : str
        What is counted (shown beside the bar).
    total : int, optional
        Steps expected; None shows a running count.
    echo : callable, optional
        Prints one line when not on a terminal (default: ``print``).
    live : bool, optional
        Force the bar on or off; default: whether standard output is a terminal.

    Examples
    --------
    >>> with Progress("wraps", total=2, live=False) as p:
    ...     p.step("wrap 1 done")
    ...     p.step("wrap 2 done")
    wrap 1 done
    wrap 2 done
    """

    def __init__(self, label, total=None, echo=None, live=None):
        self.label, self.total, self.echo = label, total, echo or print
        self.live = sys.stdout.isatty() if live is None else live
        self._bar = self._task = None

    def __enter__(self):
        if self.live:
            import rich.progress as rp

            self._bar = rp.Progress(rp.SpinnerColumn(), rp.TextColumn("{task.description}"),
                                    rp.BarColumn(), rp.MofNCompleteColumn(),
                                    rp.TimeElapsedColumn(), transient=True)
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total)
        return self

    def step(self, text=None, advance=1):
        """Count ``advance`` steps done and print ``text`` (a line, or None)."""
        if self._bar is None:
            if text is not None:
                self.echo(text)
            return
        if text is not None:
            self._bar.console.print(text, markup=False, highlight=False, soft_wrap=True)
        self._bar.advance(self._task, advance)

    def status(self, text):
        """Say what is being done now (the bar's label on a terminal; nothing in a pipe)."""
        if self._bar is not None:
            self._bar.update(self._task, description=f"{self.label}: {text}")

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.stop()
        return False
