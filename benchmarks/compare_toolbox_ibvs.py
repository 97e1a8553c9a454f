"""Classical IBVS of Peter Corke's Machine Vision Toolbox for Python on experiment F, against ours.

    pip install machinevision-toolbox-python   # not a uvservo dependency
    python benchmarks/compare_toolbox_ibvs.py [--steps 300] [--depth true|desired] [--rounds 5]

In one process: the toolbox's ``IBVS`` (point features, analytic interaction
matrix with the true or the desired depth, a free-flying camera) on the
paper's F motion (170 deg about and 0.5 m along the optical axis) with our
six target points, and uvservo's reference control step
(``examples/configs/reference_kinematic.toml``: kinematic PUMA 560, pinhole
camera, projected points, trifocal features, least-squares Jacobian,
proportional law, image-spiral path) on the same motion, in turns, ``--rounds``
times. Prints the median time of one step of each in every round, the ratio
of each round (issue 12's goal: toolbox / uvservo >= 2), their median, and how
far the toolbox's camera retreats (the classical failure on F).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def toolbox_ibvs(steps: int, depth: str):
    """Run the toolbox's IBVS on F; per-step times (s) and camera-centre distances to the target (m)."""
    from machinevisiontoolbox import CentralCamera
    from machinevisiontoolbox.VisualServo import IBVS
    from spatialmath import SE3

    from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
    from uvservo.math.transforms import euler_xyz_deg, make_transform

    P = DEFAULT_TARGET_POINTS_M.T  # (3, N), world = initial camera frame
    T_d = make_transform(euler_xyz_deg([0, 0, 170]), [0.0, 0.0, 0.5])
    camera = CentralCamera(f=800, rho=1, imagesize=[1000, 1000], pp=[500, 500], pose=SE3())
    p_d = CentralCamera(f=800, rho=1, imagesize=[1000, 1000], pp=[500, 500], pose=SE3(T_d)).project_point(P)
    Z = None if depth == "true" else float(np.mean((np.linalg.inv(T_d) @ np.vstack([P, np.ones(P.shape[1])]))[2]))
    ibvs = IBVS(camera, P=P, p_d=p_d, depth=Z, lmbda=0.1, pose_0=SE3(), graphics=False)
    ibvs.init()
    times, distances = [], []
    centroid = P.mean(axis=1)
    for k in range(steps):
        t0 = time.perf_counter()
        status = ibvs.step(k)
        times.append(time.perf_counter() - t0)
        distances.append(float(np.linalg.norm(ibvs.camera.pose.t - centroid)))
        if status:
            break
    return np.array(times), np.array(distances), centroid, T_d


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--depth", choices=["true", "desired"], default="true")
    parser.add_argument("--rounds", type=int, default=5, help="turns of the two, each giving a ratio")
    args = parser.parse_args(argv)
    try:
        import machinevisiontoolbox  # noqa: F401
    except ImportError:
        raise SystemExit("needs the Machine Vision Toolbox: pip install machinevision-toolbox-python") from None
    import uvservo
    from uvservo import Pipeline
    config = uvservo.load_config(ROOT / "examples/configs/reference_kinematic.toml", ["run.progress=false"])
    pipeline = Pipeline.from_config(config)
    ratios = []
    for k in range(args.rounds):
        times, distances, centroid, T_d = toolbox_ibvs(args.steps, args.depth)
        record = pipeline.run(config.scenario)
        explored = set(record.explorations)
        # the last step sent no command and has no time (NaN)
        ours = np.array([t for j, t in enumerate(record.step_time_s) if j not in explored and np.isfinite(t)])
        ratios.append(np.median(times) / np.median(ours))
        print(f"round {k + 1}: toolbox IBVS median step {np.median(times) * 1e6:.0f} us, uvservo {np.median(ours) * 1e6:.0f} us, "
              f"ratio {ratios[-1]:.2f}")
    start_d = distances[0]
    goal_d = float(np.linalg.norm(T_d[:3, 3] - centroid))
    retreat = max(0.0, distances.max() - max(start_d, goal_d))
    print(f"toolbox IBVS ({args.depth} depth): {len(times)} steps, max retreat {retreat:.2f} m, final distance to target "
          f"{distances[-1]:.2f} m")
    print(f"uvservo reference step: {len(ours)} steps; {record.status}, max retreat {record.max_retreat_m:.3f} m")
    ratio = float(np.median(ratios))
    print(f"ratio toolbox / uvservo: {ratio:.2f}, median of {args.rounds} rounds (goal >= 2: {'met' if ratio >= 2 else 'not met'})")


if __name__ == "__main__":
    main()
