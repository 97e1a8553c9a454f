"""Kinematic trials per minute: the sweep of examples/random_goals.py, and where one trial's time goes.

Issue 12's goal: 1,000 kinematic trials in at most 60 s with 2 local
workers. Two figures, in one run:

1. the wall time of ``examples/random_goals.py``'s sweep (``-n 1000 --seed 0
   --workers 2`` by default: the reference pipeline, reference_kinematic.toml,
   on 1000 random goals), and the CPU time of all its processes;
2. one trial's CPU time, median over ``--profile`` trials run here in one
   process, split into its phases: the goal's inverse kinematics, teaching
   (the start view and its noise; the goal view, the teaching frame and the
   exploratory Jacobian) and the loop.

Run:

    python benchmarks/bench_trials.py [-n 1000] [--workers 2] [--profile 20]

The machine is shared: the CPU time says what two free cores would take
(CPU time / 2, plus the start of the workers).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 60.0

__all__ = ["main"]


def _cpu_s() -> float:
    """CPU time of this process and of its finished children, s."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _phases(n: int, seed: int) -> tuple[float, dict[str, float]]:
    """Median CPU time (s) of one trial and mean CPU time (s) per trial of each phase, over ``n`` trials."""
    import random_goals as rg

    import uvservo.math.kinematics as kinematics
    import uvservo_plugins.robots.puma560 as puma560
    from uvservo.math.goals import sample_goals
    from uvservo.servo.loop import Servo

    spent: dict[str, float] = defaultdict(float)
    patched = []

    def timed(owner, name, label):
        original = getattr(owner, name)

        def wrapper(*args, **kwargs):
            t0 = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                spent[label] += time.process_time() - t0

        setattr(owner, name, wrapper)
        patched.append((owner, name, original))

    timed(puma560, "inverse_kinematics", "inverse kinematics")
    timed(Servo, "teach_start", "teaching: start view")
    timed(Servo, "teach_goal", "teaching: goal, frame, J_desired")
    timed(Servo, "_loop", "loop")
    try:
        goals = sample_goals(n, seed, pivot="camera")
        jobs = [(str(rg.REFERENCE_CONFIG), [], i, goals.rotation_deg[i].tolist(), goals.translation_m[i].tolist(), "camera")
                for i in range(n)]
        rg.run_goal(*jobs[0])  # imports and caches, untimed
        spent.clear()
        trial = []
        for job in jobs:
            t0 = time.process_time()
            rg.run_goal(*job)
            trial.append(time.process_time() - t0)
    finally:
        for owner, name, original in patched:
            setattr(owner, name, original)
    return float(np.median(trial)), {k: v / n for k, v in spent.items()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=1000, help="trials of the sweep (default 1000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--profile", type=int, default=20, help="trials timed phase by phase in this process")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT / "examples"))
    import random_goals as rg

    median_trial, phases = _phases(args.profile, args.seed)
    print(f"one trial (reference_kinematic.toml, first {args.profile} goals of seed {args.seed}), CPU time: "
          f"median {median_trial * 1e3:.0f} ms")
    for label, seconds in sorted(phases.items(), key=lambda kv: -kv[1]):
        print(f"  {label:<34}{seconds * 1e3:>7.1f} ms")

    cpu0, t0 = _cpu_s(), time.perf_counter()
    result = rg.sweep(args.n, args.seed, workers=args.workers)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
    s = result["summary"]
    print(f"sweep: {args.n} trials, {args.workers} workers: wall {wall:.1f} s, CPU {cpu:.1f} s "
          f"({cpu / args.n * 1e3:.0f} ms a trial); success {s['success']} / {s['reachable']} reachable")
    print(f"wall time {wall:.1f} s against the goal of {GOAL_S:.0f} s per 1000 trials scaled to {args.n}: "
          f"{'met' if wall <= GOAL_S * args.n / 1000 else 'not met'}; "
          f"on {args.workers} free cores the CPU time gives {cpu / args.workers:.1f} s")


if __name__ == "__main__":
    main()
