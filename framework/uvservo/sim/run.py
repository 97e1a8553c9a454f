"""A simulated run: the world, the servo loop, and the evaluation."""

from __future__ import annotations

from typing import Any, Callable, Sequence

from uvservo.config import ScenarioConfig
from uvservo.servo import Servo, Teaching, guarded

from .evaluation import RunRecord
from .interfaces import Scene
from .world import World

__all__ = ["simulate"]


def simulate(
    servo: Servo,
    scenario: ScenarioConfig | None = None,
    scene: Scene | None = None,
    config: dict[str, Any] | None = None,
    observers: Sequence[Callable[[int, Servo, World, RunRecord], None]] = (),
) -> RunRecord:
    """Run ``servo`` in simulation on ``scenario`` and evaluate it against ground truth.

    The world places the robot at its start and the target, solves IK for
    the goal, and does what a person does on hardware: stands the robot at
    the start to show it the initial view, at the goal to teach it, and back
    at the start. The loop then servos on its own; the world records the true
    camera pose at every step beside the loop's record.

    ``config`` is the resolved configuration written into the record;
    ``observers`` are called as ``observer(k, servo, world, record)`` at every
    observed step, after the ground truth is recorded (to save images, say:
    ``servo.sensing.last_observation`` is what the camera gave).
    """
    scenario = scenario or ScenarioConfig()
    robot = servo.robot
    world = World(robot, servo.camera)
    record = RunRecord(config=config)
    truth = record.truth
    ok, goal = guarded(record, robot, lambda: world.set_scenario(scenario, scene), "teaching")
    if world.scene is not None:
        truth.target_world = world.scene.points_world
    if not ok:
        return record
    truth.T_world_cam_desired = goal.T_world_cam_desired
    record.q_start = goal.q_start
    servo.camera.reseed(servo.run_config.seed)

    def teach() -> Teaching:
        start = servo.teach_start()
        world.place(goal.q_desired)
        taught = servo.teach_goal(start)
        world.place(goal.q_start)
        return taught

    ok, teaching = guarded(record, robot, teach, "teaching")
    if not ok:
        return record
    def on_step(k: int) -> None:
        truth.T_world_cam.append(servo.camera.last_pose)  # the pose of the capture the loop just made
        for observer in observers:
            observer(k, servo, world, record)

    return servo.run(teaching, record, on_step=on_step)
