"""Sweep a pipeline config over seeded random goals and tabulate the outcome.

The goals come from :func:`uvservo.math.goals.sample_goals`: roll about the
optical axis uniform in +-180 deg, tilt up to 20 deg, translation in
x, y +-0.15 m, z -0.20..+0.45 m, the target fully in view at the goal.

    python examples/random_goals.py -n 200 --seed 0 --workers 2 --out runs/random_goals.json
    python examples/random_goals.py -n 50 --set control.beta=0.5 --set estimator.name=broyden

``--set`` overrides are applied to the config as in ``uvservo run``; the
``[scenario]`` table of the config is replaced by each goal. The goals run
through the study harness (``uvservo.study.run_all`` on its executor, one
``uvservo.study.Row`` per goal).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

import uvservo
from uvservo.math.goals import DEFAULT_TRANSLATION_BOX_M, sample_goals
from uvservo.study import Executor, Row, run_all
from uvservo.study.goals import first_step_points_left, goal_jobs

REFERENCE_CONFIG = Path(__file__).resolve().parent / "configs" / "reference_kinematic.toml"
#: a converged run must also keep its points in view and retreat less than this
MAX_RETREAT_M = 0.25


def _finite(value):
    return None if value is None or not np.isfinite(value) else float(value)


def goal_row(row: Row) -> dict:
    """A JSON-able row of one goal's outcome (None where not measured)."""
    return {
        "index": row["index"],
        "status": row.status,
        "reason": row.reason,
        "iterations": row.iterations,
        "explorations": row.explorations,
        "final_position_error_m": _finite(row.final_position_error_m),
        "final_rotation_error_deg": _finite(row.final_rotation_error_deg),
        "max_retreat_m": _finite(row.max_retreat_m),
        "points_left_image": row.points_left_image,
        "first_step_points_left": first_step_points_left(row.arrays["points"]),
        "wall_time_s": row.wall_time_s,
    }


def success(row: dict) -> bool:
    """Converged, every point in view throughout, retreat below ``MAX_RETREAT_M``."""
    return (
        row["status"] == "converged"
        and not row["points_left_image"]
        and row["max_retreat_m"] is not None
        and row["max_retreat_m"] < MAX_RETREAT_M
    )


def sweep(n: int, seed: int, config_path=REFERENCE_CONFIG, overrides=(), pivot: str = "camera", workers: int = 1) -> dict:
    """Sample ``n`` goals with ``seed`` and run ``config_path`` on each."""
    goals = sample_goals(n, seed, pivot=pivot)
    jobs = goal_jobs(config_path, overrides, goals, records=("points",))
    t0 = time.perf_counter()
    rows = [goal_row(row) for row in run_all(jobs, Executor(workers))]
    wall = time.perf_counter() - t0
    for i, row in enumerate(rows):
        row.update(
            rotation_deg=goals.rotation_deg[i].tolist(),
            translation_m=goals.translation_m[i].tolist(),
            roll_deg=float(goals.roll_deg[i]),
            tilt_deg=float(goals.tilt_deg[i]),
            tilt_axis_deg=float(goals.tilt_axis_deg[i]),
            success=success(row),
        )
    return {
        "config": str(config_path),
        "overrides": list(overrides),
        "n": n,
        "seed": seed,
        "pivot": pivot,
        "translation_box_m": DEFAULT_TRANSLATION_BOX_M.tolist(),
        "candidates_drawn": goals.attempts,
        "workers": workers,
        "wall_time_s": wall,
        "summary": summarize(rows),
        "goals": rows,
    }


def summarize(rows: list[dict]) -> dict:
    reachable = [r for r in rows if r["status"] != "unreachable"]
    ok = [r for r in reachable if success(r)]
    converged = [r for r in reachable if r["status"] == "converged"]
    retreats = [r["max_retreat_m"] for r in reachable if r["max_retreat_m"] is not None]
    return {
        "goals": len(rows),
        "unreachable": len(rows) - len(reachable),
        "reachable": len(reachable),
        "converged": len(converged),
        "success": len(ok),
        "success_rate": len(ok) / len(reachable) if reachable else float("nan"),
        "iterations_median_converged": statistics.median(r["iterations"] for r in converged) if converged else None,
        "iterations_max_converged": max((r["iterations"] for r in converged), default=None),
        "max_retreat_m": max(retreats, default=None),
        "max_retreat_m_converged": max((r["max_retreat_m"] for r in converged if r["max_retreat_m"] is not None), default=None),
        "points_left_image": sum(r["points_left_image"] for r in reachable),
        "statuses": dict(Counter(r["status"] for r in rows).most_common()),
    }


def fmt(value, spec: str = ".3f") -> str:
    return "n/a" if value is None else f"{value:{spec}}"


def format_table(result: dict) -> str:
    s = result["summary"]
    lines = [
        f"config            {result['config']}  {' '.join('--set ' + o for o in result['overrides'])}".rstrip(),
        f"goals             {s['goals']} (seed {result['seed']}, pivot {result['pivot']}, "
        f"{result['candidates_drawn']} candidates drawn)",
        f"unreachable       {s['unreachable']}",
        f"success           {s['success']} / {s['reachable']} reachable = {100 * s['success_rate']:.1f} %"
        f"  (converged, points in view, retreat < {MAX_RETREAT_M} m)",
        f"converged         {s['converged']}",
        f"iterations        median {fmt(s['iterations_median_converged'], 'g')}, "
        f"max {fmt(s['iterations_max_converged'], 'g')} (converged runs)",
        f"max retreat       {fmt(s['max_retreat_m_converged'])} m converged, {fmt(s['max_retreat_m'])} m all",
        f"points left image {s['points_left_image']} runs",
        "statuses          " + ", ".join(f"{k}: {v}" for k, v in s["statuses"].items()),
        f"wall time         {result['wall_time_s']:.1f} s ({result['workers']} worker(s))",
    ]
    failures = [r for r in result["goals"] if not r["success"] and r["status"] != "unreachable"]
    if failures:
        lines.append("failures:")
        lines.append("  idx  roll_deg tilt_deg   tx_m   ty_m   tz_m  status           iters retreat_m  left@step")
        for r in failures:
            t = r["translation_m"]
            lines.append(
                f"  {r['index']:>3} {r['roll_deg']:>9.1f} {r['tilt_deg']:>8.1f} {t[0]:>6.3f} {t[1]:>6.3f} {t[2]:>6.3f}"
                f"  {r['status']:<16} {r['iterations']:>5} {fmt(r['max_retreat_m']):>9}  {r['first_step_points_left']}"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", type=int, default=200, help="number of goals (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goal sampler (default 0)")
    parser.add_argument("--config", default=str(REFERENCE_CONFIG), help=f"pipeline TOML (default: {REFERENCE_CONFIG.relative_to(REFERENCE_CONFIG.parents[2])})")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--pivot", choices=("camera", "target"), default="camera", help="rotation pivot of the goals")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--out", metavar="FILE", help="write the per-goal results as JSON here")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers takes a number of processes >= 1; got {args.workers}")
    try:
        # fail early on a bad key: component parameters are checked when built
        uvservo.Pipeline.from_config(uvservo.load_config(args.config, args.set))
    except uvservo.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result = sweep(args.n, args.seed, args.config, args.set, args.pivot, args.workers)
    print(format_table(result))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote             {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
