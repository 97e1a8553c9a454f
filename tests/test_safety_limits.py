"""The safety settings of [run]: each stops or refuses a motion, and the robot is stopped on every way out.

Runs are simulated (free-flying camera, pinhole, image points, Broyden),
seconds each; the robot is wrapped to count its commands and stops.
"""

from __future__ import annotations

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.errors import ConfigError

from helpers import make_pipeline

SCENARIO = ScenarioConfig(translation_m=(0.05, 0.03, -0.04), rotation_deg=(0.0, 0.0, 10.0))


class CountingRobot(uvservo.make("robot", "free-camera").__class__):
    """The free-flying camera, its commands' joint steps and its stops counted."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.steps: list[np.ndarray] = []
        self.stops = 0

    def apply_velocity(self, qdot, dt):
        self.steps.append(np.asarray(qdot, dtype=float) * dt)
        super().apply_velocity(qdot, dt)

    def stop(self):
        self.stops += 1
        super().stop()


def _run(seed: int = 0, confirm=None, camera="pinhole", **run):
    robot = CountingRobot()
    pipeline = make_pipeline(run=RunConfig(progress=False, max_iterations=300, seed=seed, **run), robot=robot, camera=camera)
    from uvservo.sim import simulate

    record = simulate(pipeline.servo(confirm=confirm), SCENARIO)
    return record, robot


@pytest.mark.parametrize("seed", [0, 1])
def test_max_joint_step_scales_every_command_down_to_it(seed):
    free, _ = _run(seed)
    largest_free = max(float(np.abs(s).max()) for s in free.qdot)
    bound = largest_free / 4
    record, robot = _run(seed, max_joint_step_rad=bound)
    assert largest_free > bound
    assert max(float(np.abs(step).max()) for step in robot.steps) <= bound * (1 + 1e-9)
    assert record.status == "converged", record.reason
    # scaled, not clipped per joint: the direction of the first command is kept
    first_free, first = free.qdot[0], record.qdot[0]
    np.testing.assert_allclose(first / np.linalg.norm(first), first_free / np.linalg.norm(first_free), atol=1e-9)


def test_a_command_leaving_the_joint_box_ends_the_run_before_the_robot_moves_there():
    free, _ = _run()
    q0 = free.q[0]
    box = [(v - 0.5, v + 0.5) for v in q0]
    j = int(np.argmax(np.abs(free.q[-1] - q0)))
    reach = 0.5 * abs(free.q[-1][j] - q0[j])
    box[j] = (q0[j] - reach, q0[j] + reach)
    record, robot = _run(joint_box_rad=box)
    assert record.status == "joint_limit"
    assert f"joint {j + 1} would reach" in record.reason and "run.joint_box_rad" in record.reason
    lo, hi = np.array(box).T
    assert all(np.all((q >= lo - 1e-12) & (q <= hi + 1e-12)) for q in record.q)
    assert robot.stops >= 1


def test_the_joint_box_must_fit_the_robot():
    with pytest.raises(ConfigError, match="joint_box_rad has 2"):
        _run(joint_box_rad=[(-1, 1), (-1, 1)])
    with pytest.raises(ValueError, match="lower < upper"):
        RunConfig(joint_box_rad=[(1, -1)])


def test_the_config_refuses_exploration_amplitudes_beyond_the_bound():
    with pytest.raises(ValueError, match="exploration_step_rad = 0.02 rad"):
        RunConfig(max_exploration_amplitude_rad=0.01, exploration_step_rad=0.02, teach_baseline_rad=0.005)
    with pytest.raises(ValueError, match="teach_baseline_rad = 0.05 rad"):
        RunConfig(max_exploration_amplitude_rad=0.01)


def test_an_exploration_step_set_by_the_noise_beyond_the_bound_is_refused_before_the_robot_moves():
    # 0.5 px of noise resolves the exploration step to about 0.05 rad
    camera = uvservo.make("camera", "pinhole", noise_std_px=0.5)
    record, robot = _run(camera=camera, max_exploration_amplitude_rad=0.01, teach_baseline_rad=0.005)
    assert record.status == "safety_limit", record.reason
    assert "an exploratory motion would displace a joint by 0.04" in record.reason
    assert max(float(np.abs(s).max()) for s in robot.steps if s.any()) <= 0.01 + 1e-12
    assert robot.stops >= 1


def test_confirm_is_asked_before_every_motion_of_the_servos_own():
    asked: list[str] = []
    record, _ = _run(confirm=lambda d: asked.append(d) or True)
    assert record.status == "converged", record.reason
    kinds = [d.split(":")[0] for d in asked]
    assert kinds[:4] == ["dithered views", "auxiliary teaching views", "exploratory motions for J_desired at the goal",
                         "servo from where the robot stands to the taught goal"]
    assert kinds.count("exploratory motions for an exploration episode at step 0") == (0 in record.explorations)


@pytest.mark.parametrize("decline_at", [0, 1, 2, 3])
def test_a_declined_motion_ends_the_run_declined_and_the_robot_still(decline_at):
    asked: list[str] = []
    holder: dict = {}

    def confirm(description):
        asked.append(description)
        holder["steps_then"] = len(holder["robot"].steps)
        return len(asked) <= decline_at

    import uvservo.sim

    robot = CountingRobot()
    holder["robot"] = robot
    pipeline = make_pipeline(run=RunConfig(progress=False, max_iterations=300), robot=robot)
    record = uvservo.sim.simulate(pipeline.servo(confirm=confirm), SCENARIO)
    assert record.status == "declined", record.reason
    assert asked[-1] in record.reason
    assert robot.stops >= 1
    after = robot.steps[holder["steps_then"]:]
    assert all(not step.any() for step in after)  # after the decline only the stop's zero velocity
    assert record.iterations == 0


def test_a_non_true_answer_declines():
    record, _ = _run(confirm=lambda d: "yes")
    assert record.status == "declined"
