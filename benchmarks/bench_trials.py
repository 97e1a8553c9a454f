"""Kinematic trials per minute: the 1000-trial sweep, and where its CPU time goes.

Issue 12's goal: 1,000 kinematic trials in at most 60 s with 2 local
workers, i.e. ``uvservo sweep examples/sweeps/throughput.toml --workers 2``
(1000 random goals of examples/random_goals.py on reference_kinematic.toml).
Three figures, in one run:

1. start-up: the CPU time a fresh interpreter spends importing what a worker
   runs, and its first trial beyond a later one (lazy imports). A spawned or
   Dask worker pays it once; ``--workers N`` forks its workers from the
   collecting process, which has imported all of it, so they pay almost none;
2. one trial's CPU time by phase, medians (means beside them) over
   ``--profile`` trials of the sweep run here in one process exactly as a
   worker runs them (``uvservo.study.run_jobs``) and stored as the
   collecting process stores them (``uvservo.study.store.store_trial``, into a
   temporary directory): the setup (the trial's config, the pipeline built
   through the registry, the world and the goal with its inverse kinematics),
   teaching, the loop, the record's summary, the rest of the trial (the
   record's config, its padding, placing the robot) and the bookkeeping;
3. the sweep itself, run here (``uvservo.study.sweep.run_sweep`` with figures, into
   a temporary directory): its wall time and the CPU time of all its
   processes, of the collecting process and of the workers.

Run:

    python benchmarks/bench_trials.py [-n 1000] [--workers 2] [--profile 100] [--sweep examples/sweeps/throughput.toml]

The machine is shared: the CPU time says what free cores would take (CPU
time / workers, plus the start-up). CPU time itself grows when other jobs
compete for the caches and memory of the same machine: compare figures
taken in the same minutes.
"""

from __future__ import annotations

import argparse
import io
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "examples" / "sweeps" / "throughput.toml"
GOAL_S = 60.0

__all__ = ["main"]

#: the phases of one trial, in the order they run
PHASES = (
    "setup: config (--set, validation)",
    "setup: pipeline (registry, components)",
    "setup: world, goal pose, IK",
    "teaching: start view",
    "teaching: goal, frame, J_desired",
    "loop",
    "record summary, path length",
    "the rest (config dump, record padding, glue)",
    "bookkeeping (summary.json, row)",
)


def _cpu(who) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


_STARTUP = """
import json, sys, time
t0 = time.process_time()
from uvservo.study import run_jobs
from uvservo.study.plan import load_sweep
t1 = time.process_time()
sweep = load_sweep(sys.argv[1])
items = [sweep.job(t) for t in sweep.trials()[:2]]
t2 = time.process_time()
run_jobs(items[:1])
t3 = time.process_time()
run_jobs(items[1:])
t4 = time.process_time()
print(json.dumps({"imports": t1 - t0, "first": t3 - t2, "second": t4 - t3}))
"""


def startup(sweep_path: Path) -> dict[str, float]:
    """CPU time (s) of a fresh interpreter: all of it, its imports, its first and second trials."""
    c0 = _cpu(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", _STARTUP, str(sweep_path)], check=True, capture_output=True, text=True)
    total = _cpu(resource.RUSAGE_CHILDREN) - c0
    return {"process": total, **json.loads(out.stdout.strip().splitlines()[-1])}


def phases(sweep_path: Path, n: int) -> tuple[dict[str, list[float]], list[float]]:
    """CPU time (s) of each phase of each of the first ``n`` trials, and of each whole trial (bookkeeping included)."""
    import uvservo.study.core as core
    from uvservo.pipeline import Pipeline
    from uvservo.study import run_jobs
    from uvservo.study.plan import load_sweep
    from uvservo.study.store import store_trial
    from uvservo.servo.loop import Servo
    from uvservo.sim import evaluation, world

    sweep = load_sweep(sweep_path)
    sweep.validate()
    trials = sweep.trials()[:n]
    spent: dict[str, float] = defaultdict(float)
    patched = []

    def timed(owner, name, label, wrap=lambda f: f):
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        call = getattr(owner, name)

        def wrapper(*args, **kwargs):
            t0 = time.process_time()
            try:
                return call(*args, **kwargs)
            finally:
                spent[label] += time.process_time() - t0

        setattr(owner, name, wrap(wrapper))
        patched.append((owner, name, original))

    config, pipeline, goal, start, teach, loop, summary, other, books = PHASES
    timed(core, "apply_overrides", config)
    timed(core, "parse_config", config)
    timed(Pipeline, "from_config", pipeline, wrap=lambda f: staticmethod(f))
    timed(world.World, "set_scenario", goal)
    timed(Servo, "teach_start", start)
    timed(Servo, "teach_goal", teach)
    timed(Servo, "_loop", loop)
    timed(evaluation.RunRecord, "summary", summary)
    by_phase: dict[str, list[float]] = {label: [] for label in PHASES}
    whole = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            first = trials[0]
            run_jobs([sweep.job(first)])  # lazy imports, untimed
            for t in trials:
                spent.clear()
                t0 = time.process_time()
                [row] = run_jobs([sweep.job(t)])
                t1 = time.process_time()
                store_trial(t, row, sweep.config_hash(t), Path(tmp), sweep.spec.criteria)
                t2 = time.process_time()
                spent[other] = (t1 - t0) - sum(v for k, v in spent.items() if k != other)
                spent[books] = t2 - t1
                for label in PHASES:
                    by_phase[label].append(spent.get(label, 0.0))
                whole.append(t2 - t0)
    finally:
        for owner, name, original in reversed(patched):
            setattr(owner, name, original)
    return by_phase, whole


def run_sweep(sweep_path: Path, n: int | None, workers: int) -> dict:
    """The sweep run here: wall time (s), CPU time (s) of this process and of the workers, the rows."""
    with tempfile.TemporaryDirectory() as out:
        own0, kids0, t0 = _cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
        from uvservo.study.plan import load_sweep
        from uvservo.study.sweep import run_sweep

        sweep = load_sweep(sweep_path)
        outcome = run_sweep(sweep, out, workers=workers, limit=n, stream=io.StringIO())
        wall = time.perf_counter() - t0
        own, kids = _cpu(resource.RUSAGE_SELF) - own0, _cpu(resource.RUSAGE_CHILDREN) - kids0
    return {"wall": wall, "collecting": own, "workers": kids, "outcome": outcome}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=None, help="trials of the sweep (default: all of it)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--profile", type=int, default=100, help="trials timed phase by phase in this process (default 100)")
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="the sweep file (default examples/sweeps/throughput.toml)")
    parser.add_argument("--no-sweep", action="store_true", help="time the start-up and the phases only")
    args = parser.parse_args(argv)
    path = args.sweep.resolve()
    try:
        shown = path.relative_to(ROOT)
    except ValueError:
        shown = path

    s = startup(path)
    print(f"start-up of a fresh interpreter ({sys.executable}): {s['process']:.2f} s CPU in all; imports "
          f"{s['imports']:.2f} s; its first trial {s['first'] * 1e3:.0f} ms, the second {s['second'] * 1e3:.0f} ms "
          "(forked workers inherit the imports)")

    by_phase, whole = phases(path, args.profile)
    print(f"one trial of {shown}, CPU time over its first {args.profile} trials in one process "
          f"(median {statistics.median(whole) * 1e3:.1f} ms, mean {np.mean(whole) * 1e3:.1f} ms):")
    print(f"  {'phase':<44}{'median':>9}{'mean':>9}")
    groups: dict[str, list[np.ndarray]] = defaultdict(list)
    for label in PHASES:
        v = np.asarray(by_phase[label])
        groups[label.split(":")[0] if ":" in label else label].append(v)
        print(f"  {label:<44}{np.median(v) * 1e3:>7.2f} ms{v.mean() * 1e3:>6.2f} ms")
    for name in ("setup", "teaching"):
        v = np.sum(groups[name], axis=0)
        print(f"  {name + ', all of it':<44}{np.median(v) * 1e3:>7.2f} ms{v.mean() * 1e3:>6.2f} ms")
    outside = np.sum([by_phase[k] for k in PHASES if k.startswith(("setup: config", "setup: pipeline", "record", "the rest",
                                                                       "bookkeeping"))], axis=0)
    print(f"  {'not the servo (all but goal, teaching, loop)':<44}"
          f"{np.median(outside) * 1e3:>7.2f} ms{outside.mean() * 1e3:>6.2f} ms")

    if args.no_sweep:
        return
    r = run_sweep(path, args.n, args.workers)
    outcome = r["outcome"]
    ran = max(outcome.ran, 1)
    cpu = r["collecting"] + r["workers"]
    stats = outcome.statistics[0] if outcome.statistics else {}
    print(f"sweep {shown}: {outcome.ran} trials, {args.workers} workers: wall {r['wall']:.1f} s, CPU {cpu:.1f} s in all "
          f"({cpu / ran * 1e3:.1f} ms a trial): the collecting process {r['collecting']:.2f} s, the workers "
          f"{r['workers']:.1f} s; success {stats.get('success')} / {stats.get('reachable')} reachable")
    w = np.array([row["wall_time_s"] for row in outcome.rows if row.get("wall_time_s") is not None])
    if len(w):
        top = np.sort(w)[::-1]
        k = max(1, len(w) // 100)
        print(f"trial wall times (the run alone): median {np.median(w) * 1e3:.0f} ms, 90th percentile "
              f"{np.percentile(w, 90) * 1e3:.0f} ms, 99th {np.percentile(w, 99) * 1e3:.0f} ms, max {w.max() * 1e3:.0f} ms; "
              f"the longest 1 % take {100 * top[:k].sum() / w.sum():.1f} % of the time; on {args.workers} workers they "
              f"add to {w.sum() / args.workers:.1f} s a worker")
    print(f"wall time {r['wall'] + s['imports']:.1f} s with the start-up's imports, against the goal of {GOAL_S:.0f} s "
          f"per 1000 trials scaled to {ran}: {'met' if r['wall'] + s['imports'] <= GOAL_S * ran / 1000 else 'not met'}; "
          f"on {args.workers} free cores the CPU time gives {cpu / args.workers + s['imports']:.1f} s")


if __name__ == "__main__":
    main()
