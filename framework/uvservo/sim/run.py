"""A simulated run: the world, the servo loop, and the evaluation."""

from __future__ import annotations

from typing import Any, Callable, Sequence

from uvservo.config import ScenarioConfig
from uvservo.errors import ConfigError
from uvservo.record import ServoRecord
from uvservo.servo import Servo, Teaching, guarded

from .evaluation import GroundTruth, RunRecord
from .interfaces import Scene
from .world import World

__all__ = ["simulate"]


def simulate(
    servo: Servo,
    scenario: ScenarioConfig | None = None,
    scene: Scene | None = None,
    config: dict[str, Any] | None = None,
    observers: Sequence[Callable[[int, Servo, World, ServoRecord], None]] = (),
) -> RunRecord:
    """Run ``servo`` in simulation on ``scenario`` and evaluate it against ground truth.

    The world places the robot at its start and the target, solves IK for
    the goal, and does what a person does on hardware: stands the robot at
    the start to show it the initial view, at the goal to teach it, and back
    at the start. The loop then servos on its own and writes its own record,
    which has no place for truth; the simulation keeps the true camera pose
    of every step in its own :class:`~uvservo.sim.GroundTruth` and merges it
    in afterwards.

    ``config`` is the resolved configuration written into the record (the
    servo's own when None); ``observers`` are called as
    ``observer(k, servo, world, record)`` at every observed step, after the
    ground truth is recorded, with the loop's record so far (to save images,
    say: ``servo.sensing.last_observation`` is what the camera gave).
    """
    scenario = scenario or ScenarioConfig()
    if scenario.mount == "eye-to-hand" and servo.estimator.analytic:
        raise ConfigError(
            f"scenario.mount = 'eye-to-hand' with the calibrated estimator {type(servo.estimator).__name__}: its "
            "interaction matrix models a camera the robot carries (eye-in-hand); use an online estimator "
            "(least-squares, robust, broyden, rls, kalman) for a camera fixed in the room"
        )
    config = config if config is not None else servo.config
    robot = servo.robot
    world = World(robot, servo.camera)
    truth = GroundTruth()
    early = ServoRecord(config=config)  # the record of a run that ends at teaching
    components = servo.components
    ok, goal = guarded(early, robot, lambda: world.set_scenario(scenario, scene), "teaching", components=components)
    if world.scene is not None:
        truth.target_world = world.scene.points_world
    carried = world.mount == "eye-to-hand"
    if carried:
        truth.mount = "eye-to-hand"
        truth.target_local = world.carried_target.points
    if not ok:
        return RunRecord.merge(early, truth)
    truth.T_world_cam_desired = goal.T_world_cam_desired
    if carried:
        truth.T_world_target_desired = goal.T_world_target_desired
    early.q_start = goal.q_start
    servo.camera.reseed(servo.run_config.seed)

    def teach() -> Teaching:
        start = servo.teach_start()
        world.place(goal.q_desired)
        taught = servo.teach_goal(start)
        world.place(goal.q_start)
        return taught

    ok, teaching = guarded(early, robot, teach, "teaching", components=components)
    if not ok:
        return RunRecord.merge(early, truth)

    def on_step(k: int, record: ServoRecord) -> None:
        truth.T_world_cam.append(servo.camera.last_pose)  # the pose of the capture the loop just made
        if carried:  # and where the hand held the target then
            truth.T_world_target.append(servo.camera.last_scene.T_world_target)
        for observer in observers:
            observer(k, servo, world, record)

    return RunRecord.merge(servo.run(teaching, on_step=on_step), truth, config)
