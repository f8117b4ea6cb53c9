"""``posecom run --resume`` (issue 10, part 4): a killed or interrupted run continued from its
folder gives the uninterrupted run's planes, stop reason and hyperparameters."""

import json
import os
import signal
import subprocess
import sys

import pytest

from hostile import interrupting
from posecom.io.rundir import LOCK_NAME

RUN = ("run", "--object", "sphere", "--max-wraps", "7", "--no-figures")
POSECOM = (sys.executable, "-c", "from posecom.cli import main; main()")


def _posecom(*args):
    return subprocess.run([*POSECOM, *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def _kill_after(k, out, *args):
    """Start a run and SIGKILL it once its k-th wrap line is printed; the lines seen."""
    proc = subprocess.Popen([*POSECOM, *RUN, *map(str, args), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    seen = 0
    for line in proc.stdout:
        if line.lstrip().startswith(f"{seen + 1}/"):
            seen += 1
            if seen == k:
                proc.send_signal(signal.SIGKILL)
                break
    proc.wait(timeout=60)
    proc.stdout.close()
    return seen, proc.returncode


def _session(out):
    """(plane, why, hyperparameters, LML, u of every plane) per iteration, and the stop."""
    doc = json.loads((out / "session.json").read_text())
    return ([(it["plane"]["index"], it["plane"]["direction"], it["why"],
              it["hyperparameters"], it["log_marginal_likelihood"], it["uncertainties"])
             for it in doc["iterations"]], doc["stop_reason"])


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The uninterrupted runs: noise-free, with a noisy skin, on a turntable."""
    runs = {}
    for noise in ((), ("--skin-noise", "0.001", "0.05"), ("--turntable", "0,180")):
        out = tmp_path_factory.mktemp("whole") / "r"
        result = _posecom(*RUN, *noise, "--out", out)
        assert result.returncode == 0, result.stderr
        runs[noise] = _session(out)
    return runs


@pytest.mark.slow
@pytest.mark.parametrize(("k", "noise"), [(2, ()), (5, ()),
                                          (3, ("--skin-noise", "0.001", "0.05")),
                                          (3, ("--turntable", "0,180"))])
def test_kill_9_then_resume_gives_the_uninterrupted_run(uninterrupted, tmp_path, k, noise):
    out = tmp_path / "r"
    seen, code = _kill_after(k, out, *noise)
    assert (seen, code) == (k, -signal.SIGKILL)
    assert (out / LOCK_NAME).exists()  # the killed process's lock, stale now
    done = len(json.loads((out / "state.json").read_text())["explorer"]["iterations"])
    assert done in (k - 1, k)  # the state of the last iteration written before the kill
    result = _posecom("run", "--resume", "--out", out)
    assert result.returncode == 0, result.stderr
    assert f"resuming the run in {out}/ after {done} wrap{'' if done == 1 else 's'}" in \
        result.stdout
    planes, stop = _session(out)
    if "--turntable" not in noise:
        assert (planes, stop) == uninterrupted[noise]
    else:  # the same wraps and choices; the numbers to rounding (1e-15 relative, not bit for bit)
        whole, whole_stop = uninterrupted[noise]
        assert stop == whole_stop and [p[:3] for p in planes] == [p[:3] for p in whole]
        for (*_, h, lml, u), (*_, h0, lml0, u0) in zip(planes, whole, strict=True):
            assert h == pytest.approx(h0, rel=1e-9) and lml == pytest.approx(lml0, rel=1e-9)
            assert {k: v for k, v in u.items() if v is not None} == pytest.approx(
                {k: v for k, v in u0.items() if v is not None}, rel=1e-9)
    assert len(json.loads((out / "wraps.json").read_text())["wraps"]) == len(planes)
    assert (out / "estimate.ply").exists() and not (out / LOCK_NAME).exists()
    again = _posecom("run", "--resume", "--out", out)
    assert again.returncode == 2 and "holds a finished run (stop_reason max wraps)" in again.stderr


def test_resume_refuses_a_live_lock_and_bad_requests(run, tmp_path):
    out = tmp_path / "r"
    result = run("run", "--resume", "--out", out)
    assert result.exit_code == 2 and "holds no run to resume" in result.output
    assert "--resume needs --out" in run("run", "--resume").output
    assert "drop --object, --max-wraps" in run("run", "--resume", "--object", "apple",
                                                "--max-wraps", 5, "--out", out).output
    assert "not both" in run("run", "--resume", "--overwrite", "--out", out).output
    out.mkdir()
    (out / "session.json").write_text(json.dumps({"iterations": [], "stop_reason": None}))
    assert "has no state.json" in run("run", "--resume", "--out", out).output
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / LOCK_NAME).write_text(json.dumps({"pid": sleeper.pid, "host": os.uname()[1],
                                                 "command": "run", "started": 0}))
        result = run("run", "--resume", "--out", out)
        assert result.exit_code == 2 and f"in use by posecom run (pid {sleeper.pid}" in \
            result.output
    finally:
        sleeper.kill()
        sleeper.wait()


def test_an_interrupted_run_resumes(run, tmp_path, monkeypatch):
    import posecom.simulator.session as simulate

    whole = tmp_path / "whole"
    assert run(*RUN, "--max-wraps", 6, "--out", whole).exit_code == 0
    real = simulate.plan_wrap
    out = tmp_path / "r"
    monkeypatch.setattr(simulate, "plan_wrap", interrupting(real, 5))
    interrupted = run(*RUN, "--max-wraps", 6, "--out", out)
    assert interrupted.exit_code == 130
    stopped = json.loads((out / "session.json").read_text())
    assert stopped["stop_reason"] == "interrupted"
    assert 0.0 <= stopped["unsupported_share"] <= 1.0  # its estimate says how well supported
    assert stopped["low_confidence"]  # four wraps: far from complete, and the line says so
    assert f"; low confidence: {stopped['low_confidence']}" in interrupted.output
    monkeypatch.setattr(simulate, "plan_wrap", real)
    result = run("run", "--resume", "--out", out)
    assert result.exit_code == 0 and "after 4 wraps" in result.output
    assert _session(out) == _session(whole)
    assert not (out / "figures").exists()  # the run's own --no-figures, kept by the resume


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="zombies are read from Linux /proc")
def test_a_killed_process_not_yet_reaped_holds_no_lock():
    """A run killed with SIGKILL is a zombie until its parent reaps it: it holds no lock then
    (a resume right after the kill is not refused as "in use")."""
    import time

    from posecom.io.rundir import pid_alive

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert pid_alive(child.pid)
        child.send_signal(signal.SIGKILL)
        for _ in range(200):  # not reaped (no wait): a zombie once the kernel has killed it
            with open(f"/proc/{child.pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    break
            time.sleep(0.01)
        assert not pid_alive(child.pid)
        assert os.path.exists(f"/proc/{child.pid}")  # still there, but ended
    finally:
        child.wait()
    assert not pid_alive(child.pid)


def test_an_interrupted_turntable_run_recommends_among_its_own_candidates(run, tmp_path,
                                                                         monkeypatch):
    """The estimate written after a Ctrl-C in a fit (the wrap made, not yet told) measures
    the turntable's candidates (plane and table angle), not the plain planes."""
    from posecom.session.engine import Explorer

    monkeypatch.setattr(Explorer, "_steering_assessment",
                        interrupting(Explorer._steering_assessment, 2))
    out = tmp_path / "t"
    assert run(*RUN, "--turntable", "0,180", "--out", out).exit_code == 130
    doc = json.loads((out / "session.json").read_text())
    last = doc["iterations"][-1]
    assert doc["stop_reason"] == "interrupted" and last["why"] == "interrupted"
    # candidates of the table at 180 deg are numbered from 16 on (angle x 16 planes + plane)
    indices = {int(key.rstrip("abcdeflosw-")) for key in last["uncertainties"]}
    assert max(indices) >= 16 and len(last["uncertainties"]) > 48


@pytest.mark.parametrize("table", [(), ("--turntable", "0,180")])
def test_a_run_stopped_before_its_first_wrap_resumes(run, tmp_path, monkeypatch, table):
    """session.json, wraps.json's header (with the turntable) and state.json are written
    before the first wrap: a Ctrl-C (or a kill) then leaves a run that resumes."""
    import posecom.simulator.session as simulate
    import posecom.wrapping.planner as planner

    monkeypatch.setattr(simulate, "plan_wrap", interrupting(planner.plan_wrap, 1))
    monkeypatch.setattr(planner, "plan_wrap", interrupting(planner.plan_wrap, 1))
    out = tmp_path / "r"
    result = run(*RUN, *table, "--out", out)
    assert result.exit_code == 130 and "nothing to estimate" in result.output
    assert f"posecom run --resume --out {out}" in result.output
    monkeypatch.undo()
    result = run("run", "--resume", "--out", out)
    assert result.exit_code == 0, result.output
    assert f"resuming the run in {out}/ after 0 wraps" in result.output
    assert json.loads((out / "session.json").read_text())["stop_reason"] != "interrupted"


def test_sigint_during_a_fit_says_which_wrap_a_resume_makes_again(run, tmp_path, monkeypatch):
    from posecom.session.engine import Explorer

    tell, calls = Explorer.tell, []

    def interrupted_tell(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:  # the third wrap is made and recorded, its fit interrupted
            raise KeyboardInterrupt
        return tell(self, *args, **kwargs)

    monkeypatch.setattr(Explorer, "tell", interrupted_tell)
    out = tmp_path / "r"
    result = run(*RUN, "--out", out)
    assert result.exit_code == 130
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("interrupted after 3 wraps (the last one made after the last "
                           "printed row: estimated here, made again by a resume)"), last
    monkeypatch.undo()
    result = run("run", "--resume", "--out", out)
    assert result.exit_code == 0, result.output
    assert "after 2 wraps (wrap 3, made but not yet estimated" in result.output
