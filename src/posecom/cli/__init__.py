"""The command line, thin: each command parses its options, calls the package, prints.

:func:`main` is the ``posecom`` console entry point (``posecom.cli:main``); its commands are in
:mod:`posecom.cli.commands` (``objects``, ``wrap``, ``run``, ``estimate``, ``evaluate``,
``report``) and :mod:`posecom.cli.bench` (``bench``), their shared options in
:mod:`posecom.cli.options`.
"""

from .commands import main

__all__ = ["main"]
