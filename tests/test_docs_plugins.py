"""docs/plugins.md runs as written.

The page's ```python blocks preceded by ``<!-- test -->`` are executed in
order, in one namespace; the others are compiled. Its example components
pass the conformance kit, and its hardware example servos paper experiment B
to convergence through stand-in drivers. The stand-ins forward to a
simulated PUMA 560 and simulated cameras and offer nothing but the driver
calls the page names: the example classes never see a pose, a scene or IK.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.kinds import kind_of
from uvservo.math.transforms import pose_error
from uvservo.sim import World

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"
MARK = "<!-- test -->"

#: paper experiment B
EXPERIMENT_B = ScenarioConfig(translation_m=(0.054, 0.054, -0.054))


def code_blocks(text: str, language: str) -> list[tuple[int, bool, str]]:
    """``(line, marked, code)`` of every fenced block of ``language``; marked when ``MARK`` is the line before."""
    lines = text.splitlines()
    out = []
    k = 0
    while k < len(lines):
        if lines[k].strip() == f"```{language}":
            start = k + 1
            end = start
            while lines[end].strip() != "```":
                end += 1
            marked = k > 0 and lines[k - 1].strip() == MARK
            out.append((start + 1, marked, "\n".join(lines[start:end]) + "\n"))
            k = end
        k += 1
    return out


# ---------------------------------------------------------------- stand-in drivers


class StandInArm:
    """An arm controller driver (the page's ``ArmDriver``), moving a simulated robot."""

    def __init__(self, sim_robot):
        self._robot = sim_robot

    def joint_limits(self):
        return self._robot.joint_limits.tolist()

    def read_joints(self):
        return self._robot.q.tolist()

    def send_joint_velocity(self, qdot, duration_s):
        self._robot.apply_velocity(np.asarray(qdot, float), duration_s)

    def stop(self):
        self._robot.apply_velocity(np.zeros(self._robot.n_joints), 0.0)

    def close(self):
        self.closed = True


class StandInVideoCapture:
    """The part of ``cv2.VideoCapture`` the page uses, giving BGR frames of a simulated image camera."""

    def __init__(self, sim_camera):
        self._camera = sim_camera

    def isOpened(self):
        return True

    def get(self, prop):
        width, height = self._camera.image_size
        return {cv2.CAP_PROP_FRAME_WIDTH: float(width), cv2.CAP_PROP_FRAME_HEIGHT: float(height)}.get(prop, 0.0)

    def grab(self):
        return True

    def read(self):
        return True, cv2.cvtColor(self._camera.capture().image, cv2.COLOR_GRAY2BGR)

    def release(self):
        self.closed = True


class StandInTracker:
    """A marker tracker (the page's ``MarkerTracker``) reporting what a simulated point camera sees."""

    def __init__(self, sim_camera):
        self._camera = sim_camera

    def image_size(self):
        return self._camera.image_size

    def markers(self):
        obs = self._camera.capture()
        seen = np.all(np.isfinite(obs.points), axis=1)
        return obs.ids[seen].tolist(), obs.points[seen].tolist()

    def close(self):
        self.closed = True


def simulated_world(camera: str):
    """A PUMA 560 and ``camera`` in a world set up for experiment B, and the goal."""
    world = World(uvservo.make("robot", "puma560"), uvservo.make("camera", camera))
    goal = world.set_scenario(EXPERIMENT_B)
    return world, goal


STAND_INS = {
    "make_stand_in_arm": lambda: StandInArm(uvservo.make("robot", "puma560")),
    "make_stand_in_video_capture": lambda: StandInVideoCapture(simulated_world("rendered")[0].camera),
    "make_stand_in_tracker": lambda: StandInTracker(simulated_world("pinhole")[0].camera),
}


@pytest.fixture(scope="module")
def doc() -> dict:
    """The namespace of the page's marked blocks, executed in order."""
    namespace = {"__name__": "docs_plugins", **STAND_INS}
    for line, marked, code in code_blocks(DOC.read_text(), "python"):
        if marked:
            exec(compile(code, f"{DOC}:{line}", "exec"), namespace)
    return namespace


# ---------------------------------------------------------------- the page


def test_the_page_has_marked_blocks_and_every_python_block_compiles():
    blocks = code_blocks(DOC.read_text(), "python")
    assert sum(marked for _, marked, _ in blocks) >= 8
    for line, _, code in blocks:
        compile(code, f"{DOC}:{line}", "exec")


def test_the_entry_point_tables_name_real_groups():
    groups = re.findall(r'^\[project\.entry-points\."([^"]+)"\]', DOC.read_text(), flags=re.M)
    assert groups
    for group in groups:
        assert kind_of(group).group == group


def test_the_marked_blocks_run(doc):
    for name in ("ArmRobot", "VideoCaptureCamera", "TrackerCamera", "BorderFeatureExtractor", "CentredPointsFeature",
                 "SecantJacobianEstimator", "PseudoInverseControlLaw", "servo_on_hardware"):
        assert name in doc, name


@pytest.mark.parametrize("test", ["test_arm_robot_conformance", "test_video_capture_camera_conformance",
                                  "test_tracker_camera_conformance"])
def test_the_page_s_conformance_tests_pass(doc, test):
    doc[test]()


@pytest.mark.parametrize(
    "kind, name",
    [("feature_extractors", "BorderFeatureExtractor"), ("projective_features", "CentredPointsFeature"),
     ("jacobian_estimators", "SecantJacobianEstimator"), ("control_laws", "PseudoInverseControlLaw")],
)
def test_the_example_components_pass_the_kit(doc, kind, name):
    from uvservo.testing import check_component

    check_component(kind, doc[name])


def test_a_component_without_config_takes_no_parameters(doc):
    with pytest.raises(uvservo.ConfigError, match="CentredPointsFeature takes no parameters"):
        doc["CentredPointsFeature"](scale=2.0)


def test_the_arm_refuses_a_command_before_it_reaches_the_controller(doc):
    sent = []

    class Recording(StandInArm):
        def send_joint_velocity(self, qdot, duration_s):
            sent.append(qdot)
            super().send_joint_velocity(qdot, duration_s)

    robot = doc["ArmRobot"](resources={"driver": Recording(uvservo.make("robot", "puma560"))})
    upper = robot.joint_limits[0, 1]
    qdot = np.zeros(6)
    qdot[0] = upper - robot.q[0] + 0.005  # inside the controller's limit, past the margin
    with pytest.raises(uvservo.JointLimitError):
        robot.apply_velocity(qdot, 1.0)
    with pytest.raises(ValueError):
        robot.apply_velocity(np.full(6, np.nan), 1.0)
    assert sent == []


# ---------------------------------------------------------------- servoing experiment B


@pytest.mark.parametrize(
    "camera, extractor, run",
    [
        ("tracker", "projected", RunConfig(max_iterations=300, progress=False)),
        # centroids found in the images are off by up to ~0.05 px: larger exploratory motions, a looser tolerance
        ("video", "blobs", RunConfig(max_iterations=300, progress=False, exploration_step_rad=0.02, tolerance_px=0.1,
                                     settle_steps=3)),
    ],
)
def test_the_hardware_example_servos_experiment_b(doc, camera, extractor, run):
    world, goal = simulated_world("pinhole" if camera == "tracker" else "rendered")
    arm = StandInArm(world.robot)
    robot = doc["ArmRobot"](resources={"driver": arm})
    driver = StandInTracker(world.camera) if camera == "tracker" else StandInVideoCapture(world.camera)
    cam = doc["TrackerCamera" if camera == "tracker" else "VideoCaptureCamera"](resources={"driver": driver})
    shown = []

    def show(where):  # a person with a teach pendant
        shown.append(where)
        world.place(goal.q_start if where == "start" else goal.q_desired)

    record = doc["servo_on_hardware"](robot, cam, uvservo.make("feature_extractor", extractor), show, run)

    assert record.status == "converged", record.reason
    assert shown == ["start", "goal", "start"]
    assert not any(key.startswith("true_") for key in record.arrays())
    position_error_m, rotation_error_deg = pose_error(world.camera_pose(), goal.T_world_cam_desired)
    assert position_error_m < 1e-3 and rotation_error_deg < 0.05
    np.testing.assert_allclose(record.q[-1], goal.q_desired, atol=5e-3)
    assert record.config["run"]["max_iterations"] == 300 and record.config["robot"]["name"] == "ArmRobot"
    assert getattr(arm, "closed", False) and getattr(driver, "closed", False)  # left the pipeline: drivers closed


def test_the_drivers_are_resources_and_a_missing_one_is_named(doc):
    with pytest.raises(uvservo.RegistryError, match="needs the runtime resource 'driver'"):
        doc["ArmRobot"]()


def test_a_lost_marker_while_teaching_ends_the_run_with_its_status(doc):
    world, goal = simulated_world("pinhole")
    robot = doc["ArmRobot"](resources={"driver": StandInArm(world.robot)})
    cam = doc["TrackerCamera"](resources={"driver": StandInTracker(world.camera)}, marker_ids=(0, 1, 2, 3, 4, 5, 6))
    record = doc["servo_on_hardware"](
        robot, cam, uvservo.make("feature_extractor", "projected"), lambda where: None, RunConfig(progress=False)
    )
    assert record.status == "lost_features", record.reason
    assert record.reason.startswith("teaching: ")
    assert "[6]" in record.reason
