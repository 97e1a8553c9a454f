"""Random goals under image noise: success by pose accuracy, and exploration episodes per run.

    python benchmarks/noise_goals.py [-n 200] [--noise-px 0 0.5 1] [--points 6] [--outliers 0] [--workers 2] [--set KEY=VALUE]

Runs examples/configs/reference_kinematic.toml with only ``camera.noise_std_px``
changed (and any ``--set``) on the seeded random goals of
``uvservo.math.goals.sample_goals`` (seed 0), and prints per noise level: the
runs that converged to within the pose criteria (5 mm / 0.5 deg, and
10 mm / 1 deg from 1 px of noise on) with the points in view, the share of
them that also spent at most 3 exploration episodes, the most episodes of a
run, the median iterations, and the failures by status.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "examples" / "configs" / "reference_kinematic.toml"


def criteria(noise_px: float) -> tuple[float, float]:
    """Position (mm) and rotation (deg) bounds of a success at ``noise_px``."""
    return (10.0, 1.0) if noise_px >= 1.0 else (5.0, 0.5)


def outcome(row) -> dict:
    """What the table counts of one goal's :class:`uvservo.study.Row`."""
    return {
        "status": row.status,
        "position_mm": row.position_error_mm,
        "rotation_deg": row.rotation_error_deg,
        "in_view": row.points_stayed_in_view,
        "explorations": row.explorations,
        "iterations": row.iterations,
    }


def target(n: int) -> np.ndarray:
    """A seeded target of ``n`` points about 1 m ahead of the initial camera, ``(n, 3)`` metres."""
    rng = np.random.default_rng(5)
    return np.column_stack([rng.uniform(-0.18, 0.18, n), rng.uniform(-0.15, 0.15, n), rng.uniform(0.85, 1.2, n)])


def main(argv=None) -> None:
    from uvservo.math.goals import sample_goals
    from uvservo.study import Executor, run_all
    from uvservo.study.goals import goal_jobs

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=200, help="random goals (seed 0)")
    parser.add_argument("--noise-px", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    parser.add_argument("--config", default=str(CONFIG))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--points", type=int, default=6, help="target points: 6 (the default target) or a seeded target of this many")
    parser.add_argument("--outliers", type=float, default=0.0, help="camera.outlier_fraction")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)

    executor = Executor(args.workers)
    points = None if args.points == 6 else target(args.points)
    goals = sample_goals(args.n, seed=0, points_m=points)
    print(
        f"{Path(args.config).name}, {args.n} random goals (seed 0), {args.points} points, "
        f"outlier fraction {args.outliers:g}\n"
    )
    print("| noise (px) | criteria | success | success with <= 3 episodes | most episodes | iterations (median) | failures | wall time |")
    print("|---:|---|---:|---:|---:|---:|---|---:|")
    for noise in args.noise_px:
        overrides = [f"camera.noise_std_px={noise}", f"camera.outlier_fraction={args.outliers}", *args.set]
        jobs = goal_jobs(args.config, overrides, goals, pivot=False, points_m=points)
        t0 = time.perf_counter()
        rows = [outcome(row) for row in run_all(jobs, executor)]
        wall = time.perf_counter() - t0
        pos, rot = criteria(noise)
        ok = [r["status"] == "converged" and r["in_view"] and r["position_mm"] < pos and r["rotation_deg"] < rot for r in rows]
        ok3 = [good and r["explorations"] <= 3 for good, r in zip(ok, rows)]
        failures = Counter(
            (r["status"] if r["status"] != "converged" else f"converged beyond {pos:g} mm / {rot:g} deg")
            for good, r in zip(ok, rows)
            if not good
        )
        print(
            f"| {noise:g} | {pos:g} mm / {rot:g} deg | {sum(ok)} / {args.n} = {100 * np.mean(ok):.1f} % "
            f"| {100 * np.mean(ok3):.1f} % | {max(r['explorations'] for r in rows)} "
            f"| {np.median([r['iterations'] for r in rows]):.0f} "
            f"| {', '.join(f'{k} {v}' for k, v in failures.most_common()) or '-'} | {wall:.0f} s |"
        )


if __name__ == "__main__":
    main()
