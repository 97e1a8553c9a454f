"""Median time of one control step of the reference pipeline, and its parts.

Reference pipeline (``examples/configs/reference_kinematic.toml``): kinematic
PUMA 560, pinhole camera, projected points, trifocal features (six-point
teaching frame, per-step resection), least-squares Jacobian, proportional
law, intermediate goals along an image-space spiral; experiment F. Run:

    python benchmarks/bench_step.py [--repeats 2000] [--config examples/configs/reference_kinematic.toml]

The step is measured in the loop (``record.step_time_s``, steps without
exploratory motions); the parts are then timed one by one at a state in the
middle of that run. The parts do not add up to the step exactly: the loop
also records, checks and branches.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import uvservo
from uvservo import Pipeline
from _timing import median_time_us
from uvservo.servo.schedule import goal_schedule
from uvservo.servo.stopping import StopRules
from uvservo.sim import Scene, World

ROOT = Path(__file__).resolve().parents[1]


def loop_step_us(record) -> np.ndarray:
    """Step times (us) of the steps that sent a command without exploratory motions."""
    explored = set(record.explorations)
    return np.array([t * 1e6 for k, t in enumerate(record.step_time_s) if k not in explored and np.isfinite(t)])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "examples/configs/reference_kinematic.toml"))
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=5, help="runs of the loop; the median is over all their steps")
    args = parser.parse_args(argv)

    config = uvservo.load_config(args.config, ["run.progress=false"])
    pipe = Pipeline.from_config(config)
    records = [pipe.run(config.scenario) for _ in range(args.runs)]
    record = records[-1]
    steps = np.concatenate([loop_step_us(r) for r in records])
    print(f"run: {record.status} in {record.iterations} iterations ({len(record.explorations)} with exploratory motions)")
    print(f"control step, measured in the loop: median {np.median(steps):.0f} us over {steps.size} steps "
          f"without exploration ({args.runs} runs)")

    # the parts, at a state in the middle of the run
    robot, camera, extractor, feature, estimator, control = (
        pipe.robot, pipe.camera, pipe.extractor, pipe.feature, pipe.estimator, pipe.control)
    world = World(robot, camera, Scene(record.truth.target_world))
    mid = len(record.q) // 2
    world.place(record.q[mid])
    servo = pipe.servo()
    servo.sensing.ids = record.ids
    q = robot.q
    pts = servo.sensing.points()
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
    goal = goal_schedule(feature, p_i, p_d, s_d, pipe.run_config)
    stop = StopRules(pipe.run_config, 0.5, 1)
    limits = robot.joint_limits
    qdot = control.velocity(s, s_d, J, J0)
    zero = np.zeros(robot.n_joints)

    # the estimator's step along a walk of servo-sized steps from q (a new sample every call, as in the loop)
    walk = q + np.cumsum(rng.normal(0, 0.005, (args.repeats + 100, q.size)), axis=0)
    samples = [(x, s + J0 @ (x - q)) for x in walk]
    state = {"k": 0}

    def update_and_jacobian():
        x, s_x = samples[state["k"] % len(samples)]
        state["k"] += 1
        estimator.update(x, s_x)
        estimator.needs_exploration(x)
        return estimator.jacobian(x)

    def advance_midway(points, s_now):
        """One step of the path goal from its middle goal (put back there first, so it never reaches the end)."""
        k = len(goal._ts) // 2
        goal._k, goal.t, goal.view, goal.target, goal.done = k, goal._ts[k], goal._views[k], goal._targets[k], False
        return goal.advance(points, s_now)

    parts = {
        "robot.q": lambda: robot.q,
        "camera.capture": lambda: camera.capture(),
        "sensing.points (all three)": lambda: servo.sensing.points(),
        "feature.compute": lambda: feature.compute(p_i, pts, p_d),
        # the path is planned whole when its schedule is made (once a run, before the loop); a step only
        # looks its goal up
        "path goal: advance (a step)": lambda: advance_midway(pts, s),
        "stop.check": lambda: stop.check(1, 1.0, pts, p_d, False),
        "estimator update+jacobian": update_and_jacobian,
        "control.velocity": lambda: control.velocity(s, s_d, J, J0),
        "control.constrain": lambda: control.constrain(q, qdot, limits, 0.1),
        "robot.apply_velocity": lambda: robot.apply_velocity(zero, 0.1),
    }
    plan_us = median_time_us(lambda: goal_schedule(feature, p_i, p_d, s_d, pipe.run_config), max(1, args.repeats // 100))
    print(f"the path planned whole (once a run, before the loop): {plan_us / 1e3:.2f} ms for {len(goal._ts)} goals")
    print(f"{'part':<28}{'median us':>10}")
    for name, fn in parts.items():
        print(f"{name:<28}{median_time_us(fn, args.repeats):>10.1f}")


if __name__ == "__main__":
    main()
