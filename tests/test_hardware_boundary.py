"""The servo loop runs on what hardware gives: joint angles, velocity commands, images.

The simulated PUMA 560 and camera are wrapped in objects that expose only the
hardware interfaces of :mod:`uvservo.interfaces`, with the simulated objects
kept in closures out of the loop's reach. A person (here, the simulation's
IK) shows the robot its goal; the loop does the rest.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uvservo
import uvservo.pipeline
from uvservo import Camera, Pipeline, Robot, RunConfig, ScenarioConfig, Servo
from uvservo.config import ComponentConfig
from uvservo.errors import RegistryError, SingularJacobianError
from uvservo.math.transforms import pose_error
from uvservo.registry import default_registry
from uvservo.sim import World

from helpers import make_pipeline

ROOT = Path(__file__).resolve().parents[1]
FRAMEWORK = ROOT / "framework" / "uvservo"
PLUGINS = ROOT / "plugins" / "uvservo_plugins"


RENDERED_RUN = dict(exploration_step_rad=0.02, tolerance_px=0.1, settle_steps=3)


def hardware_robot(sim_robot) -> Robot:
    """A Robot whose only way to the simulated arm is its hardware interface."""

    class HardwareRobot(Robot):
        Config = ComponentConfig

        @property
        def n_joints(self):
            return sim_robot.n_joints

        @property
        def joint_limits(self):
            return sim_robot.joint_limits

        @property
        def q(self):
            return sim_robot.q

        def apply_velocity(self, qdot, dt):
            sim_robot.apply_velocity(qdot, dt)

    return HardwareRobot()


def hardware_camera(sim_camera) -> Camera:
    """A Camera that only captures."""

    class HardwareCamera(Camera):
        Config = ComponentConfig

        @property
        def image_size(self):
            return sim_camera.image_size

        def capture(self):
            return sim_camera.capture()

    return HardwareCamera()


@pytest.mark.parametrize("camera, extractor", [("pinhole", "projected"), ("rendered", "blobs")])
def test_experiment_b_converges_through_the_hardware_interfaces_only(camera, extractor):
    sim_robot = uvservo.make("robot", "puma560")
    sim_camera = uvservo.make("camera", camera)
    world = World(sim_robot, sim_camera)
    goal = world.set_scenario(ScenarioConfig(translation_m=(0.054, 0.054, -0.054)))

    robot, cam = hardware_robot(sim_robot), hardware_camera(sim_camera)
    for hidden in ("camera_pose", "inverse_kinematics", "reset", "q_start"):
        assert not hasattr(robot, hidden)
    assert not hasattr(cam, "render") and not hasattr(cam, "attach")

    servo = Servo(
        robot,
        cam,
        uvservo.make("feature_extractor", extractor),
        uvservo.make("projective_feature", "trifocal"),
        uvservo.make("jacobian_estimator", "least-squares"),
        uvservo.make("control_law", "proportional", gain=0.2, beta=0.5),
        # rendered centroids are off by up to ~0.05 px: larger exploratory motions, a looser tolerance
        RunConfig(max_iterations=300, progress=False, **(RENDERED_RUN if camera == "rendered" else {})),
    )
    start = servo.teach_start()
    world.place(goal.q_desired)  # a person with a teach pendant
    teaching = servo.teach_goal(start)
    world.place(goal.q_start)
    record = servo.run(teaching)

    assert record.status == "converged", record.reason
    assert record.iterations < 150
    position_error, rotation_error = pose_error(world.camera_pose(), goal.T_world_cam_desired)
    assert position_error < 1e-3 and rotation_error < 0.05
    np.testing.assert_allclose(record.q[-1], goal.q_desired, atol=5e-3)


def test_the_servo_loop_imports_nothing_of_the_simulation():
    code = (
        "import sys, uvservo.servo, uvservo.pipeline, uvservo.registry, uvservo.interfaces; "
        "print(sorted(m for m in sys.modules if m == 'uvservo.sim' or m.startswith('uvservo.sim.') "
        "or m.startswith('uvservo_plugins')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", f"importing the loop imported {out}"


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """``(line, module, names)`` of every import in ``path``, relative ones resolved against uvservo."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(FRAMEWORK.parent).with_suffix("").parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([module] if module else []))
            out.append((node.lineno, module, [a.name for a in node.names]))
    return out


def test_no_module_of_the_servo_loop_imports_the_simulation_even_lazily():
    """Static check too: a function-level import of uvservo.sim in the loop would escape the runtime test."""
    offenders = []
    for path in sorted((FRAMEWORK / "servo").rglob("*.py")) + [FRAMEWORK / "record.py", FRAMEWORK / "interfaces.py"]:
        for line, module, names in _imports(path):
            if module == "uvservo.sim" or module.startswith("uvservo.sim.") or (module == "uvservo" and "sim" in names):
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not offenders, "\n".join(offenders)


def test_the_hardware_interfaces_carry_no_ground_truth():
    for name in ("camera_pose", "inverse_kinematics", "reset", "q_start"):
        assert not hasattr(Robot, name), name
    import inspect

    assert list(inspect.signature(Camera.capture).parameters) == ["self"]
    assert not hasattr(Camera, "observe")


# ---------------------------------------------------------------- the pipeline on hardware: config, resources, close

EXAMPLES = ROOT / "examples" / "configs"
FreeCamera = uvservo.load("robots", "free-camera")
Proportional = uvservo.load("control_laws", "proportional")


def test_records_of_servo_carry_the_resolved_config():
    pipe = make_pipeline(robot="puma560")
    world = World(pipe.robot, pipe.camera)
    goal = world.set_scenario(ScenarioConfig(translation_m=(0.054, 0.054, -0.054)))
    servo = pipe.servo()
    start = servo.teach_start()
    world.place(goal.q_desired)
    teaching = servo.teach_goal(start)
    world.place(goal.q_start)
    record = servo.run(teaching)
    assert record.status == "converged", record.reason
    assert record.config == pipe.resolved_config()
    assert record.config["robot"]["name"] == "puma560" and record.config["run"]["max_iterations"] == 300
    assert record.summary()["config"] == record.config


class Closing:
    """Counts close() calls on components; one of them may raise."""

    def __init__(self, pipe, raising: dict[str, BaseException] | None = None):
        self.closed: list[str] = []
        for role, obj in pipe.components.items():
            def close(role=role, exc=(raising or {}).get(role)):
                self.closed.append(role)
                if exc is not None:
                    raise exc
            obj.close = close


ROLES = ["robot", "camera", "extractor", "feature", "estimator", "control"]


@pytest.mark.parametrize("ending", ["normal", "fault", KeyboardInterrupt, SystemExit])
def test_leaving_the_pipeline_closes_every_component_on_every_exit_path(ending):
    pipe = make_pipeline(run=RunConfig(progress=False, max_iterations=3))
    closing = Closing(pipe)
    raised = None if isinstance(ending, str) else ending
    try:
        with pipe:
            if ending == "fault":  # a run that ends by a fault returns its record
                assert pipe.run(ScenarioConfig(translation_m=(0.0, 0.0, 0.8))).status == "lost_features"
            else:
                assert pipe.run(ScenarioConfig(translation_m=(0.054, 0.054, -0.054))).iterations == 3
            if raised is not None:
                raise raised()
    except BaseException as err:
        assert raised is not None and isinstance(err, raised)
    assert sorted(closing.closed) == sorted(ROLES)


def test_every_component_is_closed_even_when_one_close_raises():
    pipe = make_pipeline()
    closing = Closing(pipe, raising={"estimator": RuntimeError("port busy"), "camera": KeyboardInterrupt()})
    with pytest.raises(RuntimeError, match="port busy") as info:
        pipe.close()
    assert sorted(closing.closed) == sorted(ROLES)
    notes = "\n".join(info.value.__notes__)
    assert "close() of the estimator" in notes and "close() of the camera" in notes and "KeyboardInterrupt" in notes


def test_a_component_shared_by_two_roles_is_closed_once():
    pipe = make_pipeline()
    calls = []
    pipe.robot.close = lambda: calls.append("robot")
    uvservo.pipeline.close_components({"robot": pipe.robot, "camera": pipe.robot})
    assert calls == ["robot"]


class Driver:
    def __init__(self):
        self.released = False


class DrivenRobot(FreeCamera):
    """A free camera that needs a driver, as an arm behind a controller's SDK does, and releases it."""

    required_resources = ("driver",)

    def close(self):
        self.resources["driver"].released = True


class BrokenControl(Proportional):
    def __init__(self, config=None, **params):
        raise SingularJacobianError("cannot start")


@pytest.fixture
def driven():
    reg = default_registry()
    added = [("robots", "driven-test-robot", DrivenRobot), ("control_laws", "broken-test-control", BrokenControl)]
    for kind, name, cls in added:
        reg.register(kind, name, cls)
    yield
    for kind, name, _ in added:
        reg._extra[kind].pop(name, None)
        reg._classes.pop((kind, name), None)


def test_runtime_resources_reach_the_component_and_are_released_by_close(driven, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text((EXAMPLES / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "driven-test-robot"'))
    config = uvservo.load_config(path, ["run.progress=false"])
    with pytest.raises(RegistryError, match="needs the runtime resource 'driver'"):
        Pipeline.from_config(config)
    driver = Driver()
    with Pipeline.from_config(config, resources={"robot": {"driver": driver}}) as pipe:
        assert pipe.robot.resources["driver"] is driver
        assert pipe.run().status == "converged"
    assert driver.released
    with pytest.raises(uvservo.ConfigError, match="'arm' is none. Roles: robot, camera"):
        Pipeline.from_config(config, resources={"arm": {"driver": driver}})


def test_components_built_before_one_fails_are_closed(driven, tmp_path):
    path = tmp_path / "c.toml"
    text = (EXAMPLES / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "driven-test-robot"')
    path.write_text(text.replace('name = "proportional"', 'name = "broken-test-control"'))
    config = uvservo.load_config(path, ["run.progress=false"])
    driver = Driver()
    with pytest.raises(SingularJacobianError, match="cannot start"):
        Pipeline.from_config(config, resources={"robot": {"driver": driver}})
    assert driver.released
