"""Camera latency, dropped frames and the servo: the success rate on random goals, continuous control at 30 Hz.

    python benchmarks/latency_table.py -n 100 --workers 2
    python benchmarks/latency_table.py -n 20 --latencies 0 2 --drop 0.1 --modes continuous look-then-move
    python benchmarks/latency_table.py -n 50 --set estimator.name=broyden --out runs/latency.json

Each row runs the config (``--config``, examples/configs/reference_kinematic.toml
by default) on the same ``-n`` seeded random goals of
``examples/random_goals.py`` (its goals, its runner and its success:
converged, every point in view throughout, retreat below 0.25 m), with the
simulated camera's clock at ``--fps`` (30 Hz by default) and:

- a latency of ``K`` frames, for each ``K`` of ``--latencies`` (0 1 2 3 by
  default): ``--set camera.latency_frames=K``;
- ``--drop`` of the frames lost (0.1 by default, none with 0):
  ``--set camera.drop_fraction=P``, no latency;

in each loop mode of ``--modes`` (``run.mode``; ``continuous`` by default:
velocity commands at the camera's rate). A continuous row runs at
``run.dt_s = 1 / fps`` with the config's ``control.gain`` (1/s) scaled by
``run.dt_s * fps``, so that each command closes the fraction of the error
that a look-then-move step of the config closes (``--keep-gain``: the
config's own dt_s and gain). It prints a Markdown table, one row
per mode and timing: the success, how many of the successful runs ended
within 1 mm of the goal (a run taught a wrong goal converges elsewhere), the iterations of the successful runs
(median), their final pose errors (median), and the failures by status.

The table and what the servo does about latency are in docs/hardware.md
("Latency and dropped frames"). It needs the cameras' timing (``camera.latency_frames``,
``camera.drop_fraction``, ``camera.fps``) and the loop's ``run.mode``; with
either missing it says which and exits 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import random_goals  # noqa: E402  (examples/random_goals.py: the goals, the runner and the success)

LATENCIES = (0, 1, 2, 3)
DROP = 0.1
FPS = 30.0
#: a successful run counts as at the goal when its final camera position is within this of the goal's, mm
AT_GOAL_MM = 1.0


def timing_overrides(mode: str, fps: float, latency_frames: int = 0, drop_fraction: float = 0.0) -> list[str]:
    """The ``--set`` overrides of one row: the loop's mode and the camera's clock and faults."""
    sets = [f"run.mode={mode}", f"camera.fps={fps!r}", f"camera.latency_frames={int(latency_frames)}"]
    if drop_fraction > 0:
        sets.append(f"camera.drop_fraction={drop_fraction!r}")
    return sets


def per_frame_overrides(mode: str, fps: float, config: str, overrides) -> list[str]:
    """Continuous control at the camera's rate with the config's gain per command: ``run.dt_s = 1 / fps`` and
    ``control.gain`` (1/s) times ``run.dt_s / (1 / fps)``, so each command closes the same fraction of the error
    as a look-then-move step of the config does; none in look-then-move mode (or a config without a gain)."""
    import uvservo

    if mode != "continuous":
        return []
    config = uvservo.load_config(config, list(overrides))
    gain = getattr(config.control, "gain", None)
    sets = [f"run.dt_s={1.0 / fps!r}"]
    if isinstance(gain, (int, float)):
        sets.append(f"control.gain={gain * config.run.dt_s * fps!r}")
    return sets


def timing_name(latency_frames: int, drop_fraction: float, fps: float) -> str:
    parts = [f"latency {latency_frames} frame{'s' if latency_frames != 1 else ''} ({1e3 * latency_frames / fps:.0f} ms)"]
    if drop_fraction > 0:
        parts.append(f"{100 * drop_fraction:g} % dropped")
    return ", ".join(parts)


def missing_support(config: str, overrides) -> str | None:
    """Why ``config`` cannot run with the timing overrides (the cameras' timing or run.mode missing); None if it can."""
    import uvservo

    try:
        uvservo.Pipeline.from_config(uvservo.load_config(config, list(overrides)))
    except uvservo.ConfigError as err:
        return str(err)
    return None


def row(mode: str, latency_frames: int, drop_fraction: float, fps: float, n: int, seed: int, config: str, overrides, workers: int,
        per_frame_gain: bool = True) -> dict:
    """One mode and timing on the random goals: random_goals.sweep's result and its row."""
    sets = [*timing_overrides(mode, fps, latency_frames, drop_fraction), *overrides]
    if per_frame_gain:
        sets += per_frame_overrides(mode, fps, config, overrides)
    result = random_goals.sweep(n, seed, config, sets, workers=workers)
    runs = [r for r in result["goals"] if r["status"] != "unreachable"]
    ok = [r for r in runs if r["success"]]
    failures = Counter(
        r["status"] if r["status"] != "converged" else "converged, points left the image or retreat" for r in runs if not r["success"]
    )
    pos = [1e3 * r["final_position_error_m"] for r in ok if r["final_position_error_m"] is not None]
    # a converged run can end away from the goal when the goal it was taught is wrong (stale frames at teaching)
    at_goal = [p for p in pos if p < AT_GOAL_MM]
    rot = [r["final_rotation_error_deg"] for r in ok if r["final_rotation_error_deg"] is not None]
    return {
        "mode": mode,
        "fps": fps,
        "latency_frames": latency_frames,
        "drop_fraction": drop_fraction,
        "timing": timing_name(latency_frames, drop_fraction, fps),
        "overrides": sets,
        "success": len(ok),
        "reachable": len(runs),
        "success_rate": len(ok) / len(runs) if runs else float("nan"),
        "at_goal": len(at_goal),
        "iterations_median": statistics.median(r["iterations"] for r in ok) if ok else None,
        "position_mm_median": statistics.median(pos) if pos else None,
        "rotation_deg_median": statistics.median(rot) if rot else None,
        "failures": dict(failures.most_common()),
        "wall_time_s": result["wall_time_s"],
        "sweep": result,
    }


def _f(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


HEADER = (
    "| mode | camera timing | success | of them within 1 mm of the goal | iterations (median) | final position error, mm (median) "
    "| final rotation error, deg (median) | failures |\n|---|---|---:|---:|---:|---:|---:|---|"
)


def table_line(r: dict) -> str:
    return (
        f"| {r['mode']} | {r['timing']} | {r['success']} / {r['reachable']} = {100 * r['success_rate']:.1f} % "
        f"| {r['at_goal']} | {_f(r['iterations_median'], 'g')} | {_f(r['position_mm_median'], '.3f')} | {_f(r['rotation_deg_median'], '.4f')} "
        f"| {', '.join(f'{k} {v}' for k, v in r['failures'].items()) or '-'} |"
    )


def table(rows: list[dict]) -> str:
    return "\n".join([HEADER, *(table_line(r) for r in rows)])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=100, help="random goals per row (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goal sampler (default 0)")
    parser.add_argument("--config", default=str(random_goals.REFERENCE_CONFIG), help="pipeline TOML of the random goals")
    parser.add_argument("--latencies", nargs="+", type=int, default=list(LATENCIES), metavar="K", help="latencies, frames (default 0 1 2 3)")
    parser.add_argument("--drop", type=float, default=DROP, help="fraction of frames dropped in the drop row (default 0.1; 0: no such row)")
    parser.add_argument("--fps", type=float, default=FPS, help="the simulated camera's frame rate, Hz (default 30)")
    parser.add_argument("--modes", nargs="+", default=["continuous"], metavar="MODE", help="run.mode values (default: continuous)")
    parser.add_argument("--keep-gain", action="store_true",
                        help="continuous rows keep the config's run.dt_s and control.gain (default: dt_s = 1 / fps, and the gain "
                        "scaled to close the same fraction of the error per command)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--out", metavar="FILE", help="write every row (and its runs) as JSON here")
    args = parser.parse_args(argv)
    if args.n < 1 or args.workers < 1 or any(k < 0 for k in args.latencies) or not 0 <= args.drop < 1:
        parser.error("-n and --workers take numbers >= 1, --latencies frames >= 0, --drop a fraction in [0, 1)")
    timings = [(k, 0.0) for k in args.latencies] + ([(0, args.drop)] if args.drop > 0 else [])
    for mode in args.modes:
        why = missing_support(args.config, [*timing_overrides(mode, args.fps, max(args.latencies), args.drop), *args.set])
        if why is not None:
            print(f"error: this table needs the simulated cameras' timing (camera.latency_frames, camera.drop_fraction, camera.fps) "
                  f"and the loop's run.mode = {mode!r}: {why}", file=sys.stderr)
            return 2
    print(f"{Path(args.config).name}: {args.n} random goals (seed {args.seed}) per row, camera at {args.fps:g} Hz, "
          f"examples/random_goals.py's success\n")
    print(HEADER, flush=True)
    rows = []
    for mode in args.modes:
        for latency, drop in timings:
            r = row(mode, latency, drop, args.fps, args.n, args.seed, args.config, args.set, args.workers, not args.keep_gain)
            rows.append(r)
            print(table_line(r), flush=True)
    if args.out:
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"fps": args.fps, "rows": rows}, indent=1, default=float) + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
