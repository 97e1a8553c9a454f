"""Lens distortion and the uncalibrated servo: every feature with and without a lens, on random goals and on F.

    python benchmarks/distortion_goals.py -n 100 --workers 2
    python benchmarks/distortion_goals.py -n 0 --experiment examples/configs/reference.toml
    python benchmarks/distortion_goals.py -n 50 --features trifocal --distortion -0.35 0.12 0 0 0

For each feature (``feature.name``) and each lens (none, and ``--distortion``,
by default a typical webcam's ``[-0.25, 0.08, 0, 0, 0]``), the config
(``--config``, examples/configs/reference_kinematic.toml by default) runs:

- on ``-n`` seeded random goals of ``examples/random_goals.py`` (its goals,
  its runner and its success: converged, every point in view throughout,
  retreat below 0.25 m), one row per feature and lens: the success, the
  final pose errors of the successful runs (median and largest), the
  iterations and the failures by status;
- with ``--experiment CONFIG`` (repeatable), on that config's own scenario
  (the reference configs: experiment F, 170 deg about and 50 cm along the
  optical axis), one row per feature and lens.

The servo is given no model of the lens: the camera distorts, the features
are computed on the distorted points.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import random_goals  # noqa: E402  (examples/random_goals.py: the goals, the runner and the success)

FEATURES = ("trifocal", "epipolar", "homography", "image-points")
WEBCAM = (-0.25, 0.08, 0.0, 0.0, 0.0)


def lens_override(distortion) -> list[str]:
    """``--set`` of a lens; none for the ideal pinhole."""
    if not any(distortion):
        return []
    return [f"camera.distortion=[{', '.join(f'{d:g}' for d in distortion)}]"]


def lens_name(distortion) -> str:
    return "none" if not any(distortion) else "[" + ", ".join(f"{d:g}" for d in distortion) + "]"


def goals_row(feature: str, distortion, n: int, seed: int, config: str, overrides, workers: int) -> dict:
    """The random goals of ``feature`` through the lens ``distortion``: random_goals.sweep's result and a row."""
    sets = [f"feature.name={feature}", *lens_override(distortion), *overrides]
    result = random_goals.sweep(n, seed, config, sets, workers=workers)
    rows = [r for r in result["goals"] if r["status"] != "unreachable"]
    ok = [r for r in rows if r["success"]]
    pos = [1e3 * r["final_position_error_m"] for r in ok]
    rot = [r["final_rotation_error_deg"] for r in ok]
    failures = Counter(
        r["status"] if r["status"] != "converged" else "converged, points left the image or retreat"
        for r in rows
        if not r["success"]
    )
    return {
        "feature": feature,
        "lens": lens_name(distortion),
        "success": len(ok),
        "reachable": len(rows),
        "success_rate": len(ok) / len(rows) if rows else float("nan"),
        "position_mm_median": statistics.median(pos) if pos else None,
        "position_mm_max": max(pos, default=None),
        "rotation_deg_median": statistics.median(rot) if rot else None,
        "rotation_deg_max": max(rot, default=None),
        "iterations_median": statistics.median(r["iterations"] for r in ok) if ok else None,
        "failures": dict(failures.most_common()),
        "wall_time_s": result["wall_time_s"],
        "sweep": result,
    }


def experiment_row(feature: str, distortion, config: str, overrides) -> dict:
    """``config``'s own scenario with ``feature`` through the lens ``distortion``."""
    import uvservo

    sets = ["run.progress=false", f"feature.name={feature}", *lens_override(distortion), *overrides]
    t0 = time.perf_counter()
    record = uvservo.Pipeline.from_config(uvservo.load_config(config, sets)).run()
    return {
        "config": config,
        "feature": feature,
        "lens": lens_name(distortion),
        "status": record.status,
        "reason": record.reason,
        "iterations": record.iterations,
        "explorations": len(record.explorations),
        "position_mm": 1e3 * record.final_position_error_m,
        "rotation_deg": record.final_rotation_error_deg,
        "max_retreat_m": record.max_retreat_m,
        "points_left_image": record.points_left_image,
        "wall_time_s": time.perf_counter() - t0,
    }


def _f(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def goals_table(rows: list[dict]) -> str:
    lines = [
        "| feature | lens | success | final position error, mm (median / max) | final rotation error, deg (median / max) "
        "| iterations (median) | failures | wall time |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['feature']} | {r['lens']} | {r['success']} / {r['reachable']} = {100 * r['success_rate']:.1f} % "
            f"| {_f(r['position_mm_median'], '.3f')} / {_f(r['position_mm_max'], '.3f')} "
            f"| {_f(r['rotation_deg_median'], '.4f')} / {_f(r['rotation_deg_max'], '.4f')} "
            f"| {_f(r['iterations_median'], 'g')} "
            f"| {', '.join(f'{k} {v}' for k, v in r['failures'].items()) or '-'} | {r['wall_time_s']:.0f} s |"
        )
    return "\n".join(lines)


def experiment_table(rows: list[dict]) -> str:
    lines = [
        "| config | feature | lens | status | iterations | explorations | position error (mm) | rotation error (deg) "
        "| max retreat (m) | points left image |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {Path(r['config']).name} | {r['feature']} | {r['lens']} | {r['status']} | {r['iterations']} "
            f"| {r['explorations']} | {r['position_mm']:.3f} | {r['rotation_deg']:.4f} | {_f(r['max_retreat_m'], '.3f')} "
            f"| {'yes' if r['points_left_image'] else 'no'} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=100, help="random goals per feature and lens (default 100; 0: none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goal sampler (default 0)")
    parser.add_argument("--config", default=str(random_goals.REFERENCE_CONFIG), help="pipeline TOML of the random goals")
    parser.add_argument("--features", nargs="+", default=list(FEATURES), metavar="NAME")
    parser.add_argument("--distortion", nargs=5, type=float, default=list(WEBCAM), metavar=("K1", "K2", "P1", "P2", "K3"))
    parser.add_argument("--experiment", action="append", default=[], metavar="CONFIG", help="also run this config's own scenario")
    parser.add_argument("--workers", type=int, default=1, help="worker processes of the random goals (default 1)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--out", metavar="FILE", help="write every row (and the random goals' runs) as JSON here")
    args = parser.parse_args(argv)
    lenses = [(0.0,) * 5, tuple(args.distortion)]
    out: dict = {"distortion": list(args.distortion), "goals": [], "experiments": []}
    if args.n > 0:
        print(f"{Path(args.config).name}: {args.n} random goals (seed {args.seed}) per row, examples/random_goals.py's success\n")
        for feature in args.features:
            for lens in lenses:
                row = goals_row(feature, lens, args.n, args.seed, args.config, args.set, args.workers)
                out["goals"].append(row)
                print(goals_table([row]).splitlines()[-1] if len(out["goals"]) > 1 else goals_table([row]), flush=True)
        print()
    if args.experiment:
        print(experiment_table([]))
        for config in args.experiment:
            for feature in args.features:
                for lens in lenses:
                    row = experiment_row(feature, lens, config, args.set)
                    out["experiments"].append(row)
                    print(experiment_table([row]).splitlines()[-1], flush=True)
    if args.out:
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1, default=float) + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
