"""The conformance kit catches broken components."""

import numpy as np
import pytest
from pydantic import BaseModel

import uvservo
from uvservo import testing
from uvservo.errors import ConfigError

FreeCamera = uvservo.load("robots", "free-camera")
Pinhole = uvservo.load("cameras", "pinhole")
ImagePoints = uvservo.load("projective_features", "image-points")
Broyden = uvservo.load("jacobian_estimators", "broyden")
Proportional = uvservo.load("control_laws", "proportional")


class IgnoresDt(FreeCamera):
    def apply_velocity(self, qdot, dt):
        super().apply_velocity(qdot, 1.0)


class NoLimits(FreeCamera):
    def apply_velocity(self, qdot, dt):
        self._q = self._q + np.asarray(qdot) * dt


class FirstJointLimited(FreeCamera):
    """Checks the first joint's limits only."""

    def apply_velocity(self, qdot, dt):
        q = self._q + np.asarray(qdot) * dt
        self._check(np.r_[q[:1], np.zeros(5)], "the command")
        self._q = q


class NoLowerLimits(FreeCamera):
    """Checks the upper limits only."""

    def apply_velocity(self, qdot, dt):
        q = self._q + np.asarray(qdot) * dt
        self._check(np.maximum(q, 0.0), "the command")
        self._q = q


class BlindCapture(Pinhole):
    """Promises points but reports every one missing."""

    def capture(self):
        obs = super().capture()
        return type(obs)(image_size=obs.image_size, points=np.full_like(obs.points, np.nan), ids=obs.ids)


class NaNConstrain(Proportional):
    def constrain(self, q, qdot, joint_limits, dt):
        return np.full_like(qdot, np.nan)


class ShortConstrain(Proportional):
    def constrain(self, q, qdot, joint_limits, dt):
        return qdot[:-1]


class ClosesOnce(Proportional):
    def close(self):
        if getattr(self, "_closed", False):
            raise RuntimeError("already closed")
        self._closed = True


class NeedsDriver(Proportional):
    """A law that takes a runtime resource, as a hardware component does."""

    required_resources = ("driver",)


class SeesBehind(Pinhole):
    def render(self, T_world_cam, scene):
        obs = super().render(T_world_cam, scene)
        pts = np.nan_to_num(obs.points, nan=10.0)
        return type(obs)(image_size=obs.image_size, points=pts, ids=obs.ids)




class Unseeded(Pinhole):
    """Noise that ignores the seed."""

    Config = Pinhole.Config

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self._calls = 0

    def render(self, T_world_cam, scene):
        obs = super().render(T_world_cam, scene)
        self._calls += 1
        return type(obs)(image_size=obs.image_size, points=obs.points + 1e-3 * self._calls, ids=obs.ids)


class FlipsSign(ImagePoints):
    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self._sign = 1.0

    def compute(self, initial, current, desired):
        self._sign = -self._sign
        return self._sign * super().compute(initial, current, desired)


class NeverLearns(Broyden):
    def update(self, q, s):
        super().update(q, s)
        if self._J is not None and not hasattr(self, "_frozen"):
            self._frozen = self._J.copy()
        if hasattr(self, "_frozen"):
            self._J = self._frozen.copy()


class WrongSign(Proportional):
    def velocity(self, s, s_desired, J, J_desired):
        return -super().velocity(s, s_desired, J, J_desired)


class LooseConfig(BaseModel):
    gain: float = 1.0


class LooseConfigLaw(Proportional):
    Config = LooseConfig


@pytest.mark.parametrize(
    "kind, cls, check",
    [
        ("robots", IgnoresDt, testing.check_robot_velocity_integration),
        ("robots", NoLimits, testing.check_robot_joint_limits),
        ("robots", FirstJointLimited, testing.check_robot_joint_limits),
        ("robots", NoLowerLimits, testing.check_robot_joint_limits),
        ("cameras", BlindCapture, testing.check_camera_capture),
        ("control_laws", NaNConstrain, testing.check_control_constrain),
        ("control_laws", ShortConstrain, testing.check_control_constrain),
        ("control_laws", ClosesOnce, testing.check_close),
        ("cameras", SeesBehind, testing.check_camera_projection),
        ("cameras", Unseeded, testing.check_camera_deterministic),
        ("projective_features", FlipsSign, testing.check_feature_continuity),
        ("jacobian_estimators", NeverLearns, testing.check_estimator_recovers_linear_map),
        ("control_laws", WrongSign, testing.check_control_converges_on_linear_plant),
        ("control_laws", LooseConfigLaw, testing.check_config_model),
    ],
    ids=lambda v: getattr(v, "__name__", str(v)),
)
def test_checker_catches_broken_component(kind, cls, check):
    with pytest.raises(AssertionError, match=cls.__name__):
        check(kind, cls)
    # the same check passes on the component it was broken from
    check(kind, cls.__mro__[1])


class SixJointBroyden(Broyden):
    """Sized for a six-joint arm, whatever reset() is told."""

    def reset(self, n_joints, n_features):
        super().reset(6, n_features)


class SixJointLaw(Proportional):
    """Speed limits written out for six joints."""

    def velocity(self, s, s_desired, J, J_desired):
        qdot = super().velocity(s, s_desired, J, J_desired)
        return np.clip(qdot, -np.full(6, 0.5), np.full(6, 0.5))


class SixJointConstrain(Proportional):
    """Joint limits read as a six-joint arm's."""

    def constrain(self, q, qdot, joint_limits, dt):
        return super().constrain(q[:6], qdot[:6], joint_limits[:6], dt)


@pytest.mark.parametrize(
    "kind, cls, checks",
    [
        (
            "jacobian_estimators",
            SixJointBroyden,
            [testing.check_estimator_recovers_linear_map, testing.check_estimator_reset],
        ),
        ("control_laws", SixJointLaw, [testing.check_control_zero_error, testing.check_control_converges_on_linear_plant]),
        ("control_laws", SixJointConstrain, [testing.check_control_constrain]),
    ],
    ids=lambda v: getattr(v, "__name__", None) if isinstance(v, type) else None,
)
def test_a_component_that_assumes_six_joints_fails_on_a_redundant_arm(kind, cls, checks):
    assert testing.JOINT_COUNTS == (6, 7)
    for check in checks:
        with pytest.raises(AssertionError, match=rf"^{cls.__name__}: .*\b7\b") as err:
            check(kind, cls)
        assert "joints" in str(err.value) or "(7,)" in str(err.value), str(err.value)
        check(kind, cls.__mro__[1])


def test_check_component_runs_every_check():
    testing.check_component("robots", FreeCamera)
    with pytest.raises(AssertionError):
        testing.check_component("robots", IgnoresDt)


def test_unknown_kind():
    with pytest.raises(ValueError, match="Unknown component kind 'robotz'"):
        testing.component_checks("robotz")


def test_every_spelling_of_a_kind_gives_the_same_checks():
    names = [c.__name__ for c in testing.component_checks("jacobian_estimators")]
    for spelling in ("estimator", "jacobian_estimator", "jacobian estimator"):
        assert [c.__name__ for c in testing.component_checks(spelling)] == names


def test_the_kit_takes_a_class_with_params_or_an_instance():
    testing.check_component("estimator", (Broyden, {"alpha": 0.5}))
    testing.check_component("control", uvservo.make("control_law", "proportional", gain=0.3))
    # the parameters are used: an invalid one fails the construction check
    with pytest.raises(ConfigError, match="alpha"):
        testing.check_component("estimator", (Broyden, {"alpha": -1.0}))


def test_simulated_components_get_their_simulation_checks_and_hardware_ones_do_not():
    sim = {c.__name__ for c in testing.component_checks("robots", FreeCamera)}
    assert "check_simulated_robot_pose_and_ik" in sim
    hardware = {c.__name__ for c in testing.component_checks("robots")}
    assert "check_simulated_robot_pose_and_ik" not in hardware
    assert "check_camera_projection" in {c.__name__ for c in testing.component_checks("cameras", Pinhole)}


class WrongSignature(Broyden):
    def update(self, q):  # the interface's update takes (q, s)
        super().update(q, q)


@testing.parametrize_with_checks([("jacobian_estimators", WrongSignature)])
def test_a_failed_interface_check_is_reported_once(kind, component, check):
    """Only check_interface fails; every other check of the component is skipped, not failed again."""
    if check.__name__ == "check_interface":
        with pytest.raises(AssertionError, match=r"update\(self, q\) does not match"):
            check(kind, component)
    else:
        with pytest.raises(pytest.skip.Exception, match="failed check_interface"):
            check(kind, component)


def test_a_component_that_needs_a_resource_is_built_with_the_kits_and_named_without_it():
    with pytest.raises(testing.MissingResourceError, match=r"NeedsDriver needs the runtime resource\(s\) 'driver'"):
        testing.check_component("control_law", NeedsDriver)
    drivers = []
    testing.check_component("control_law", NeedsDriver, resources=lambda: {"driver": drivers.append(1) or object()})
    assert len(drivers) == len(testing.component_checks("control_law")) - 2  # every check but the two that build nothing
    testing.check_component("control_law", NeedsDriver, resources={"driver": object(), "unused": 1})


@testing.parametrize_with_checks([("control_laws", "needs-driver", NeedsDriver)])
def test_without_its_resource_a_components_checks_are_skipped_naming_it(kind, component, check):
    with pytest.raises(pytest.skip.Exception, match=r"NeedsDriver needs the runtime resource\(s\) 'driver'"):
        check(kind, component)


@testing.parametrize_with_checks([("control_laws", "needs-driver", NeedsDriver)], resources={"driver": object()})
def test_with_its_resource_a_components_checks_run(kind, component, check):
    check(kind, component)


def test_test_ids_name_the_kind_the_component_and_the_check():
    from uvservo.kinds import kind_of

    assert testing.check_id(kind_of("robots"), "puma560", testing.check_robot_joint_limits) == "robot-puma560-joint_limits"
    mark = testing.parametrize_with_checks([("estimator", "broyden", Broyden), ("control", Proportional)])
    ids = mark.kwargs["ids"]
    assert "jacobian_estimator-broyden-reset" in ids and "control_law-ProportionalControlLaw-constrain" in ids
    assert "jacobian_estimator-broyden-interface" in ids and len(set(ids)) == len(ids)
    registered = testing.parametrize_with_checks().kwargs["ids"]
    assert "robot-puma560-joint_limits" in registered and "control_law-proportional-constrain" in registered


def test_the_check_table_is_derived_from_the_one_table_of_kinds():
    from uvservo.kinds import KINDS

    assert list(testing.CHECKS) == list(KINDS)
    for kind in KINDS:
        names = [c.__name__ for c in testing.component_checks(kind)]
        assert names[:5] == ["check_interface", "check_config_model", "check_default_construction",
                             "check_unknown_parameter_rejected", "check_close"], kind
