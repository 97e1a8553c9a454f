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
        ("robots", NoLimits, testing.check_robot_joint_limit),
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
