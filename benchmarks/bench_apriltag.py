"""apriltag extraction on a 1000 x 1000 frame: the median time of one ``extract``, by target and corner refinement.

Issue 19's goal: at most 5 ms (median) for a tag target at 1000 x 1000. The
frames are rendered through the default pinhole camera (f = 800 px) with
``uvservo_plugins.tags.render_target``: a flat board of 2 x 3 tags and a
box with 2 x 2 tags on each of three faces, at a few poses each. Every
extraction is timed ``--repeats`` times after a warm-up; the medians are
over all of them, in wall time and in this process's CPU time (all threads). The
machine's load average and OpenCV's thread count are printed with the figures,
since other work on the machine slows them; the goal is judged on the wall time
measured with nothing else running.

Run:

    python benchmarks/bench_apriltag.py [--repeats 50] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from uvservo.interfaces import Observation
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo_plugins.tags import box_target, render_target, tag_board
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor

__all__ = ["main"]

SIZE = (1000, 1000)
K = intrinsic_matrix(800.0, 500.0, 500.0)
GOAL_MS = 5.0


def _frames(seed: int, poses: int):
    """``(name, target, [(image, truth), ...])`` for the board and the box at ``poses`` random poses each."""
    rng = np.random.default_rng(seed)
    board = tag_board(2, 3, tag_size_m=0.04)
    w, h = board.faces[0].size_m
    box = box_target(box_size_m=(0.14, 0.14, 0.14), tag_size_m=0.045)
    out = []
    for name, target, centring, depth in (
        ("board 2 x 3 tags", board, make_transform(None, np.array([-w / 2, -h / 2, 0.0])), (0.35, 0.6)),
        ("box, 3 faces x 4 tags", box, np.eye(4), (0.5, 0.7)),
    ):
        frames = []
        while len(frames) < poses:
            if target is box:
                angles = [rng.uniform(20, 35), rng.uniform(25, 45), rng.uniform(-20, 20)]
            else:
                angles = [*rng.uniform(-30, 30, 2), rng.uniform(-180, 180)]
            centre = np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(*depth)])
            T = make_transform(euler_xyz_deg(angles), centre) @ centring
            truth = project_points(K, invert_transform(T), target.points)
            if not (np.all(truth >= 10) and np.all(truth <= SIZE[0] - 10)):
                continue
            frames.append((render_target(target, K, np.eye(4), SIZE, T_world_target=T), truth))
        out.append((name, target, frames))
    return out


def _median_ms(fn, frames, repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (this process, all threads) of ``fn(observation)``, ms."""
    wall, cpu = [], []
    for image, _ in frames:
        obs = Observation(image_size=SIZE, image=image)
        for _ in range(5):
            fn(obs)
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            fn(obs)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return float(np.median(wall) * 1e3), float(np.median(cpu) * 1e3)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="timed extractions per frame")
    parser.add_argument("--poses", type=int, default=4, help="frames (random poses) per target")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses")
    args = parser.parse_args(argv)

    load_before = os.getloadavg()
    print(f"apriltag extraction, {SIZE[0]} x {SIZE[1]} px, OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads), "
          f"{os.cpu_count()} CPUs, load average {load_before[0]:.2f} before")
    header = f"{'target':<24} {'corner_refinement':<18} {'median ms':>9} {'CPU ms':>7} {'RMS px':>7} {'max px':>7}"
    print(f"{header}  goal <= {GOAL_MS:g} ms")
    for name, target, frames in _frames(args.seed, args.poses):
        for method in ("lines", "subpix", "corner-subpix", "none"):
            ex = AprilTagFeatureExtractor(tag_ids=tuple(int(t) for t in target.tag_ids), corner_refinement=method)
            ms, cpu = _median_ms(ex.extract, frames, args.repeats)
            errors = np.concatenate([ex.extract(Observation(SIZE, image=image)).xy - truth for image, truth in frames])
            norm = np.linalg.norm(errors, axis=1)  # NaN for a face out of view
            verdict = ("met" if ms <= GOAL_MS else "not met") if method == "lines" else ""
            label = f"{method} (default)" if method == "lines" else method
            rms = np.sqrt(np.nanmean(norm**2))
            print(f"{name:<24} {label:<18} {ms:9.2f} {cpu:7.2f} {rms:7.3f} {np.nanmax(norm):7.3f}  {verdict}")
        detector = AprilTagFeatureExtractor(corner_refinement="none")._detector()
        ms, cpu = _median_ms(lambda obs: detector.detectMarkers(obs.image), frames, args.repeats)
        print(f"{name:<24} {'(detection alone)':<18} {ms:9.2f} {cpu:7.2f}")
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
