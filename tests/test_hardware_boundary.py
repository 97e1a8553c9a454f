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
from uvservo import Camera, Robot, RunConfig, ScenarioConfig, Servo
from uvservo.config import ComponentConfig
from uvservo.math.transforms import pose_error
from uvservo.sim import World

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
