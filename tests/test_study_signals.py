"""``uvservo sweep`` and ``uvservo reproduce`` under a signal at seeded moments: no traceback, exit 1, and what is on
disk is whole (every stored trial or run reads back, no temporary file left); running again finishes the study."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "examples" / "sweeps" / "small.toml"
# what the ``uvservo`` console script runs: uvservo.cli.main keeps its signal handlers until the process exits, so a
# second signal while the study exits is noted, not fatal (as tests/test_cli_signals.py's console runs do)
SCRIPT = "import sys; sys.argv[0] = 'uvservo'; from uvservo.cli import main; sys.exit(main())"


def _signal_at(argv, delay_s, signals):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(delay_s)
    for k, sig in enumerate(signals):
        if proc.poll() is None:
            proc.send_signal(sig)
        time.sleep(0.05 * k)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def _no_temporaries(root: Path) -> None:
    left = [p for p in root.rglob(".*") if ".tmp" in p.name or ".partial" in p.name or ".replaced" in p.name]
    assert not left, left


# seeded moments: early (loading), in the middle of the trials, near the end (the report)
_RNG = random.Random(17)
SWEEP_CASES = [(round(_RNG.uniform(0.5, 6.0), 2), sig, workers)
               for sig, workers in ((signal.SIGINT, 1), (signal.SIGTERM, 2), (signal.SIGHUP, 1), (signal.SIGINT, 2))]


@pytest.mark.parametrize("delay, sig, workers", SWEEP_CASES, ids=[f"{d}s-{s.name}-w{w}" for d, s, w in SWEEP_CASES])
def test_a_signal_at_any_moment_of_a_sweep_keeps_every_trial_whole(tmp_path, delay, sig, workers):
    text = SMALL.read_text().replace("count = 2", "count = 6").replace(
        'base = "../configs/reference_kinematic.toml"', f'base = "{(ROOT / "examples/configs/reference_kinematic.toml").as_posix()}"')
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--out", str(out), "--workers", str(workers), "--no-figures"]
    code, stdout, stderr = _signal_at(argv, delay, [sig, signal.SIGINT])
    assert "Traceback" not in stderr, stderr
    assert code in (0, 1), stdout + stderr
    if (out / "trials").is_dir():
        for summary in (out / "trials").glob("*/summary.json"):
            assert json.loads(summary.read_text())["status"]
        _no_temporaries(out)
    if code == 1 and (out / "trials.csv").exists():
        assert "interrupted" in stderr
    code, stdout, stderr = _signal_at(argv, 0, [])
    assert code == 0, stderr
    assert (out / "trials.csv").read_text().count("\n") == 13


REPRODUCE_CASES = [(round(_RNG.uniform(1.0, 6.0), 2), sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGINT)]


@pytest.mark.parametrize("delay, sig", REPRODUCE_CASES, ids=[f"{d}s-{s.name}" for d, s in REPRODUCE_CASES])
def test_a_signal_at_any_moment_of_a_reproduction_keeps_every_run_whole(tmp_path, delay, sig):
    out = tmp_path / "out"
    argv = ["reproduce", "--out", str(out), "--only", "B", "C", "--no-nu"]
    code, stdout, stderr = _signal_at(argv, delay, [sig])
    assert "Traceback" not in stderr, stderr
    assert code in (0, 1), stdout + stderr
    if (out / "runs").is_dir():
        for run in (out / "runs").iterdir():
            if run.name.startswith("."):
                continue
            summary = json.loads((run / "summary.json").read_text())
            data = np.load(run / "record.npz")
            assert len(data["q"]) == summary["iterations"] + 1 or summary["status"] != "converged"
        _no_temporaries(out)
    code, stdout, stderr = _signal_at(argv, 0, [])
    assert code == 0, stderr
    assert "2 of 2 runs end as the paper reports" in stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_a_study_reports_is_noted_never_fatal(capsys, sig):
    """After hold() (the results are written; the outcome is being reported) a signal interrupts nothing, even one
    whose handler before the command was the default (SIGTERM's ends the process); the handlers are given back after."""
    from uvservo.study.commands import Interrupts

    class Outer:
        held = False

        def hold(self):
            self.held = True

    before = signal.getsignal(sig)
    outer = Outer()
    with Interrupts(outer) as interrupts:
        interrupts.hold()
        signal.raise_signal(sig)
        signal.raise_signal(sig)
        assert interrupts.late == [sig, sig] and not interrupts.raised
    assert outer.held and signal.getsignal(sig) is before
    assert f"uvservo: {sig.name} received while the study's results were written or reported" in capsys.readouterr().err


def test_the_first_signal_of_a_study_interrupts_and_later_ones_are_noted():
    from uvservo.study.commands import Interrupts

    with pytest.raises(KeyboardInterrupt), Interrupts() as interrupts:
        try:
            signal.raise_signal(signal.SIGINT)
            time.sleep(1)  # the handler raises here at the latest
        finally:
            signal.raise_signal(signal.SIGTERM)
    assert interrupts.raised and interrupts.late == [signal.SIGTERM]


def test_after_a_study_a_signal_while_the_process_exits_is_ignored_not_fatal():
    """Python's shutdown resets Python signal handlers to SIG_DFL, under which a late SIGTERM or SIGINT kills a process
    whose results are all written; after a study they are ignored from the exit handlers on."""
    script = (
        "import atexit, signal\n"
        "atexit.register(lambda: print('at exit', signal.getsignal(signal.SIGTERM) is signal.SIG_IGN, "
        "signal.getsignal(signal.SIGINT) is signal.SIG_IGN, flush=True))\n"
        "from uvservo.study.commands import Interrupts\n"
        "with Interrupts():\n"
        "    pass\n"
        "signal.signal(signal.SIGTERM, lambda *a: None)\n"
        "print('after', signal.getsignal(signal.SIGTERM) is signal.SIG_IGN, flush=True)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == "after False\nat exit True True\n", proc.stdout + proc.stderr
