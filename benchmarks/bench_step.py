"""Median time of one control step of the reference pipeline, and its parts.

Reference pipeline: kinematic PUMA 560, pinhole camera, trifocal features
(six-point teaching frame, per-step resection), least-squares Jacobian,
proportional law; experiment F. Run:

    python benchmarks/bench_step.py [--repeats 2000] [--config examples/configs/trifocal_f.toml]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import uvservo
from uvservo import Pipeline
from uvservo.experiments import median_time_us
from uvservo.sim import Scene, World

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "examples/configs/trifocal_f.toml"))
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args(argv)

    config = uvservo.load_config(args.config, ["run.progress=false"])
    pipe = Pipeline.from_config(config)
    record = pipe.run(config.scenario)
    loop_steps = np.array(record.step_time_s)
    explored = set(record.explorations)
    plain = np.array([t for k, t in enumerate(loop_steps) if k not in explored and np.isfinite(t)])
    print(f"run: {record.status} in {record.iterations} iterations ({len(explored)} with exploratory motions)")
    print(f"control step, measured in the loop: median {np.median(plain) * 1e6:.0f} us over {len(plain)} steps without exploration")

    # the parts, at a state in the middle of the run
    robot, camera, extractor, feature, estimator, control = (
        pipe.robot, pipe.camera, pipe.extractor, pipe.feature, pipe.estimator, pipe.control)
    world = World(robot, camera, Scene(record.target_world))
    mid = len(record.q) // 2
    world.place(record.q[mid])
    servo = pipe.servo()
    servo.sensing.ids = record.ids
    q = robot.q
    obs = camera.capture()
    pts = extractor.extract(obs).aligned(record.ids)
    p_i, p_d, s_d = record.points_initial, record.points_desired, record.s_desired
    s = feature.compute(p_i, pts, p_d)
    estimator.reset(robot.n_joints, s.size)
    rng = np.random.default_rng(0)
    J0 = servo.explorer.jacobian(lambda: feature.compute(p_i, servo.sensing.points(), p_d), on_sample=estimator.update)
    estimator.initialize(q, s, J0)
    for _ in range(50):  # a neighbourhood of samples, as along a path
        dq = rng.normal(0, 0.01, q.size)
        estimator.update(q + dq, s + J0 @ dq)
    J = estimator.jacobian(q)

    parts = {
        "robot.q": lambda: robot.q,
        "camera.capture": lambda: camera.capture(),
        "extractor.extract+align": lambda: extractor.extract(obs).aligned(record.ids),
        "feature.compute": lambda: feature.compute(p_i, pts, p_d),
        "estimator.update+jacobian": lambda: (estimator.update(q, s), estimator.jacobian(q)),
        "control.velocity": lambda: control.velocity(s, s_d, J, J0),
    }
    total = 0.0
    print(f"{'part':<28}{'median us':>10}")
    for name, fn in parts.items():
        us = median_time_us(fn, args.repeats)
        total += us
        print(f"{name:<28}{us:>10.1f}")
    print(f"{'sum of parts':<28}{total:>10.1f}")


if __name__ == "__main__":
    main()
