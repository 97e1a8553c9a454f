"""PyBullet at 1000 x 1000: the control step, its render and extraction, and the README's main job.

Issue 12's goals: the step without exploration at most 12 ms at 1000 x 1000,
and ``uvservo run examples/configs/reference.toml --out runs/reference``
(PyBullet F, rendered images) at most 20 s from start to end. In one run:

1. ``examples/configs/reference.toml`` run in this process with the camera
   rendering only the box around the markers (``camera.region = "markers"``,
   the default) and the whole image (``"full"``): the median step of the
   steps without exploratory motions, the run's status and iterations;
2. at a pose in the middle of that run, the median time of one render
   (whole image and box) and of one blob extraction;
3. with ``--command``, the main job as a command, from start to end
   (interpreter start, imports, teaching, the loop, writing the record).

Run:

    python benchmarks/bench_pybullet_step.py [--repeats 30] [--command]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import uvservo
from uvservo import Pipeline
from _timing import median_time_us
from uvservo.sim import Scene, World

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "examples" / "configs" / "reference.toml"
GOAL_STEP_MS = 12.0
GOAL_COMMAND_S = 20.0

__all__ = ["main"]


def _run(region: str):
    config = uvservo.load_config(CONFIG, ["run.progress=false", f"camera.region='{region}'"])
    pipeline = Pipeline.from_config(config)
    t0 = time.perf_counter()
    record = pipeline.run(config.scenario)
    wall = time.perf_counter() - t0
    explored = set(record.explorations)
    steps = np.array([t for k, t in enumerate(record.step_time_s) if k not in explored and np.isfinite(t)])
    return pipeline, record, wall, float(np.median(steps) * 1e3)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="renders and extractions timed at the middle pose")
    parser.add_argument("--command", action="store_true", help="also time the main job as a command")
    args = parser.parse_args(argv)

    print(f"{CONFIG.relative_to(ROOT)} (1000 x 1000 px), in this process:")
    runs = {}
    for region in ("full", "markers"):
        pipeline, record, wall, step_ms = _run(region)
        runs[region] = (pipeline, record)
        label = f"{region} (default)" if region == "markers" else region
        print(f"  camera.region={label:<18} {record.status} in {record.iterations} iterations, run {wall:.1f} s, "
              f"step without exploration: median {step_ms:.1f} ms "
              f"(goal <= {GOAL_STEP_MS:g} ms: {'met' if step_ms <= GOAL_STEP_MS else 'not met'})")

    pipeline, record = runs["full"]
    boxed = uvservo.make("cameras", "pybullet-camera", **{**pipeline.camera.config.model_dump(), "region": "markers"})
    world = World(pipeline.robot, pipeline.camera, Scene(record.truth.target_world))
    world.place(record.q[len(record.q) // 2])
    T = pipeline.robot.camera_pose()
    scene = world.scene
    observation = pipeline.camera.render(T, scene)
    parts = {
        "render, whole image": lambda: pipeline.camera.render(T, scene),
        "render, box around the markers": lambda: boxed.render(T, scene),
        "blob extraction": lambda: pipeline.extractor.extract(observation),
    }
    print(f"at the middle pose of the run, median of {args.repeats}:")
    for name, fn in parts.items():
        print(f"  {name:<32}{median_time_us(fn, args.repeats, warmup=3) / 1e3:>7.2f} ms")

    if args.command:
        with tempfile.TemporaryDirectory() as out:
            command = [str(Path(sys.executable).parent / "uvservo"), "run", str(CONFIG), "--out", str(Path(out) / "reference")]
            t0 = time.perf_counter()
            subprocess.run(command, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
        print(f"uvservo run examples/configs/reference.toml --out ...: {wall:.1f} s from start to end "
              f"(goal <= {GOAL_COMMAND_S:g} s: {'met' if wall <= GOAL_COMMAND_S else 'not met'})")


if __name__ == "__main__":
    main()
