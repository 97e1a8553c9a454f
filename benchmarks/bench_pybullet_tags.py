"""A PyBullet step with a textured tag target at 1000 x 1000: the render and the apriltag extraction, timed apart.

Issue 19's goal: a PyBullet step with a textured tag target at most 10 ms
(median). A step of a ``pybullet-camera`` with the ``apriltag`` extractor is
one TinyRenderer image of the world and one extraction; this measures both,
for a flat board of 2 x 3 tags at 1 m and a box with 2 x 2 tags on each of
three faces at 0.8 m, placed in a PyBullet world with
``World.place_tags``, through the camera's default pinhole (f = 800 px) at a
few poses each:

- the render of the whole image (at supersampling 1), and of the box of the
  image around the target's faces only (what the camera's
  ``region = "markers"`` does for marker spheres) at supersampling 1, 2 and 4;
- the extraction on the image rendered at each of them, and how far its
  corners are from the pinhole projection of the target's 3-D corners (RMS
  and worst, px).

The medians are over the poses of the medians over the repeats, in wall time
and in this process's CPU time (PyBullet's DIRECT server and OpenCV's threads
run in it). The machine's load average is printed with the figures, since
other work on the machine slows the wall time; the goal is judged on the wall
time measured with nothing else running.

Run:

    python benchmarks/bench_pybullet_tags.py [--repeats 10] [--poses 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from uvservo.interfaces import Observation
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo_plugins._pybullet_tags import facing_pose, make_tag_target, render_world, target_box
from uvservo_plugins._pybullet_world import World
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor

__all__ = ["main"]

SIZE = (1000, 1000)
K = intrinsic_matrix(800.0, 500.0, 500.0)
GOAL_MS = 10.0
#: (label, target name, turn toward the camera in degrees, distance in metres)
TARGETS = (
    ("board 2 x 3 tags, 1 m", "tag-board", (0.0, 0.0, 0.0), 1.0),
    ("box, 3 faces x 4 tags, 0.8 m", "tag-box", (45.0, 35.0, 0.0), 0.8),
)


def _median_ms(fn, repeats: int) -> tuple[float, float, object]:
    """Median wall time and median CPU time (this process, all threads) of ``fn()`` in ms, over ``repeats``
    calls after one warm-up, and its last result. PyBullet's DIRECT server runs in this process."""
    out = fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall) * 1e3), float(np.median(cpu) * 1e3), out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="timed renders and extractions per pose")
    parser.add_argument("--poses", type=int, default=3, help="camera poses per target")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    world = World()
    extractor = AprilTagFeatureExtractor()
    T_world_target = make_transform(euler_xyz_deg([10.0, 20.0, 30.0]), np.array([0.3, -0.2, 0.5]))
    print(f"PyBullet TinyRenderer, {SIZE[0]} x {SIZE[1]} px, f = {K[0, 0]:g} px, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f} before")
    print(f"{'target':<30} {'drawn':<6} {'k':>2} {'render ms':>9} {'extract ms':>10} {'step ms':>8} "
          f"{'(CPU ms':>7} {'+':>6} {'= CPU)':>6} {'RMS px':>7} {'max px':>7} {'found':>7}")
    try:
        for label, name, turn, distance in TARGETS:
            target = make_tag_target(name)
            world.place_tags(target, T_world_target)
            T_cam_target = facing_pose(target, distance, turn)
            poses = []
            for _ in range(args.poses):
                jitter = make_transform(
                    euler_xyz_deg([*rng.uniform(-8.0, 8.0, 2), rng.uniform(-180.0, 180.0)]), rng.uniform(-0.05, 0.05, 3)
                )
                poses.append(T_world_target @ invert_transform(T_cam_target) @ jitter)
            for drawn, k in (("whole", 1), ("box", 1), ("box", 2), ("box", 4)):
                render_ms, extract_ms, render_cpu, extract_cpu, errors, found, total = [], [], [], [], [], 0, 0
                for T_world_cam in poses:
                    def render():
                        # the box is part of the step: the camera computes it from the world at each frame
                        b = target_box(K, T_world_cam, world.tag_outline_world(), SIZE) if drawn == "box" else None
                        return render_world(world, K, T_world_cam, SIZE, supersampling=k, box=b)

                    ms, cpu, image = _median_ms(render, args.repeats)
                    render_ms.append(ms)
                    render_cpu.append(cpu)
                    observation = Observation(image_size=SIZE, image=image)
                    ms, cpu, points = _median_ms(lambda: extractor.extract(observation), args.repeats)
                    extract_ms.append(ms)
                    extract_cpu.append(cpu)
                    projected = project_points(K, T_world_cam, target.transformed(T_world_target))
                    truth = dict(zip(target.ids.tolist(), projected))
                    if len(points.ids):
                        errors.append(points.xy - np.array([truth[int(i)] for i in points.ids]))
                    found += len(points.ids)
                    total += len(target.ids)
                norm = np.linalg.norm(np.concatenate(errors), axis=1) if errors else np.full(1, np.nan)
                r, e = float(np.median(render_ms)), float(np.median(extract_ms))
                rc, ec = float(np.median(render_cpu)), float(np.median(extract_cpu))
                print(f"{label:<30} {drawn:<6} {k:>2} {r:9.2f} {e:10.2f} {r + e:8.2f} "
                      f"{rc:7.2f} {ec:6.2f} {rc + ec:6.2f} "
                      f"{np.sqrt(np.mean(norm ** 2)):7.3f} {norm.max():7.3f} {found:>3}/{total:<3}")
    finally:
        world.close()
    print(f"step = render + extraction; goal <= {GOAL_MS:g} ms. Load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
