"""Public conformance kit for uvservo components.

Every registered component passes these checks in uvservo's own test suite;
a plugin author runs the same suite on theirs::

    from uvservo.testing import check_component
    check_component("jacobian_estimators", MyEstimator)

or, with one pytest id per (component, check)::

    from uvservo.testing import parametrize_with_checks

    @parametrize_with_checks([("jacobian_estimators", MyEstimator)])
    def test_conformance(kind, component, check):
        check(kind, component)

A check takes ``(kind, component)`` and raises ``AssertionError`` naming
what is wrong. ``component`` is a class (built from its default config), a
``(class, params)`` pair, or an instance (rebuilt from its class and config
for each check, so checks do not disturb one another). Simulated robots and
cameras (:mod:`uvservo.sim`) get the checks of their simulation side too.
When a component fails :func:`check_interface`, the other checks of it are
skipped rather than failing again for the same reason.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable

import numpy as np

from uvservo.config import check_config_model as _check_config_model
from uvservo.config import validate_component_params
from uvservo.errors import ConfigError, JointLimitError, LostFeaturesError, RegistryError, ServoFault, UvservoError
from uvservo.interfaces import INTERFACES, Component, ImagePoints, Observation
from uvservo.kinds import kind_of
from uvservo.geometry.synthetic import synthetic_views
from uvservo.math.projection import project_points
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.sim import Scene, SimulatedCamera, SimulatedRobot

__all__ = [
    "check_component",
    "component_checks",
    "parametrize_with_checks",
    "registered_components",
    "synthetic_views",
]

Check = Callable[[str, Any], None]


class _Subject:
    """A component under check: its class and the parameters to build it with."""

    def __init__(self, component: Any):
        if isinstance(component, _Subject):
            self.cls, self.params = component.cls, component.params
        elif isinstance(component, tuple) and len(component) == 2 and isinstance(component[0], type):
            self.cls, self.params = component[0], dict(component[1])
        elif isinstance(component, type):
            self.cls, self.params = component, {}
        elif isinstance(component, Component):
            self.cls, self.params = type(component), component.config.model_dump()
        else:
            raise TypeError(f"expected a component class, a (class, params) pair or an instance, got {component!r}")
        self.__name__ = self.cls.__name__

    def build(self, **extra):
        return self.cls(**{**self.params, **extra})


def _subject(component) -> _Subject:
    return component if isinstance(component, _Subject) else _Subject(component)


def _fail(cls, msg: str):
    raise AssertionError(f"{cls.__name__}: {msg}")


def _build(cls, **params):
    return cls.build(**params) if isinstance(cls, _Subject) else cls(**params)


def _class(cls) -> type:
    return cls.cls if isinstance(cls, _Subject) else cls


# ----------------------------------------------------------------- every kind


def check_interface(kind: str, cls) -> None:
    """The class implements the kind's interface completely, with the interface's signatures, and a valid Config.

    The same checks the registry applies when it loads a plugin.
    """
    from uvservo.registry import check_component_class

    try:
        check_component_class(kind, _class(cls), f"'{cls.__name__}'")
    except RegistryError as err:
        _fail(cls, str(err))


def check_config_model(kind: str, cls) -> None:
    """``Config`` is a frozen pydantic model that forbids unknown keys."""
    try:
        _check_config_model(getattr(_class(cls), "Config", None), cls.__name__)
    except RegistryError as err:
        _fail(cls, str(err))


def check_default_construction(kind: str, cls) -> None:
    """The component builds from its default config and keeps it."""
    obj = _build(cls)
    Config = _class(cls).Config
    if not isinstance(getattr(obj, "config", None), Config):
        _fail(cls, "does not keep its validated config as .config")
    params = cls.params if isinstance(cls, _Subject) else {}
    if obj.config != validate_component_params(_class(cls), params, cls.__name__):
        _fail(cls, "changed its config while constructing")


def check_unknown_parameter_rejected(kind: str, cls) -> None:
    """A misspelt parameter is an error that names it."""
    try:
        _build(cls, no_such_parameter_xyz=1)
    except ConfigError as err:
        if "no_such_parameter_xyz" not in str(err):
            _fail(cls, f"the error for an unknown parameter does not name it: {err}")
        return
    _fail(cls, "accepted an unknown parameter 'no_such_parameter_xyz'")


# ----------------------------------------------------------------- robots


def _is_rigid(T) -> bool:
    T = np.asarray(T)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return np.allclose(R.T @ R, np.eye(3), atol=1e-8) and np.isclose(np.linalg.det(R), 1.0, atol=1e-8) and np.allclose(T[3], [0, 0, 0, 1])


def _robot_at_start(cls):
    """The robot built from defaults, placed at its start when simulated; and its q."""
    robot = _build(cls)
    if isinstance(robot, SimulatedRobot):
        robot.reset(robot.q_start)
    return robot, np.asarray(robot.q, float)


def check_robot_state(kind: str, cls) -> None:
    """Shapes of q and joint limits; q lies within the limits; q is a copy."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        _fail(cls, f"n_joints must be a positive int, got {n!r}")
    lim = np.asarray(robot.joint_limits)
    if lim.shape != (n, 2) or not np.all(lim[:, 0] < lim[:, 1]):
        _fail(cls, f"joint_limits must be (n, 2) with lower < upper, got {lim!r}")
    if q0.shape != (n,) or np.any(q0 < lim[:, 0]) or np.any(q0 > lim[:, 1]):
        _fail(cls, f"q {q0} is not an (n,) vector inside the joint limits")
    q = robot.q
    q[...] += 1.0
    if not np.allclose(robot.q, q0):
        _fail(cls, ".q must return a copy: mutating it moved the robot")


def check_robot_velocity_integration(kind: str, cls) -> None:
    """``apply_velocity(qdot, dt)`` moves the joints by ``qdot * dt``; zero keeps them."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    qdot = 0.02 * np.linspace(-1.0, 1.0, n) + 0.01
    robot.apply_velocity(qdot, 0.5)
    moved = robot.q - q0
    if not np.allclose(moved, 0.5 * qdot, atol=1e-3 * np.abs(qdot).max()):
        _fail(cls, f"apply_velocity({qdot}, 0.5) moved the joints by {moved}, expected qdot * dt")
    before = robot.q
    robot.stop()
    if not np.allclose(robot.q, before, atol=1e-9):
        _fail(cls, "stop() moved the robot")


def check_robot_rejects_bad_command(kind: str, cls) -> None:
    """A NaN or mis-shaped command is a ValueError and does not move the robot."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    bad_nan = np.zeros(n)
    bad_nan[0] = np.nan
    for bad, what in ((bad_nan, "a NaN command"), (np.zeros(n + 1), f"a command of shape ({n + 1},)")):
        try:
            robot.apply_velocity(bad, 0.1)
        except ValueError:
            pass
        else:
            _fail(cls, f"accepted {what}")
        if not np.allclose(robot.q, q0):
            _fail(cls, f"moved on {what}")


def check_robot_joint_limit(kind: str, cls) -> None:
    """A step past a joint limit raises JointLimitError without moving."""
    robot, q0 = _robot_at_start(cls)
    lim = np.asarray(robot.joint_limits)
    qdot = np.zeros(robot.n_joints)
    qdot[0] = (lim[0, 1] - q0[0]) + 0.1
    try:
        robot.apply_velocity(qdot, 1.0)
    except JointLimitError:
        pass
    else:
        _fail(cls, "moved past its upper joint limit without raising JointLimitError")
    if not np.allclose(robot.q, q0):
        _fail(cls, "moved although the command was refused")


def check_simulated_robot_pose_and_ik(kind: str, cls) -> None:
    """A simulated robot: the camera pose is a rigid transform that follows the joints; IK reaches it back."""
    robot, q0 = _robot_at_start(cls)
    T0 = robot.camera_pose()
    if not _is_rigid(T0):
        _fail(cls, f"camera_pose() is not a rigid transform: {T0}")
    rng = np.random.default_rng(0)
    q1 = q0 + rng.uniform(-0.05, 0.05, robot.n_joints)
    robot.reset(q1)
    T1 = robot.camera_pose()
    if np.allclose(T0, T1):
        _fail(cls, "camera_pose() does not change when the joints move")
    q_ik = robot.inverse_kinematics(T1, q0)
    robot.reset(q_ik)
    T2 = robot.camera_pose()
    if not np.allclose(T1, T2, atol=1e-6):
        _fail(cls, f"inverse_kinematics does not reach the pose it was given (error {np.abs(T1 - T2).max():.3g})")


# ----------------------------------------------------------------- cameras


class _FixedMount:
    """A camera mount for checks: a fixed pose and a scene."""

    def __init__(self, T_world_cam: np.ndarray, scene: Scene):
        self.T_world_cam, self.scene = T_world_cam, scene

    def camera_pose(self) -> np.ndarray:
        return self.T_world_cam


_CHECK_POINTS = np.array([[0.0, 0.0, 1.0], [0.05, -0.03, 1.2], [-0.04, 0.02, 0.9], [0.0, 0.0, -1.0]])
_CHECK_IDS = np.array([7, 3, 5, 9])


def check_camera_capture(kind: str, cls) -> None:
    """``capture()`` returns an Observation of the camera's image size (a simulated camera attached to a scene)."""
    cam = _build(cls)
    w, h = cam.image_size
    if not (w > 0 and h > 0):
        _fail(cls, f"image_size must be positive, got {(w, h)}")
    if isinstance(cam, SimulatedCamera):
        cam.reseed(0)
        cam.attach(_FixedMount(np.eye(4), Scene(_CHECK_POINTS, ids=_CHECK_IDS)))
    obs = cam.capture()
    if not isinstance(obs, Observation):
        _fail(cls, f"capture() must return an Observation, got {type(obs).__name__}")
    if obs.points is None and obs.image is None:
        _fail(cls, "capture() returned neither points nor an image")
    if obs.image is not None and np.asarray(obs.image).shape[:2] != (h, w):
        _fail(cls, f"the image has shape {np.asarray(obs.image).shape}, expected (height, width) = {(h, w)}")
    if obs.points is not None and (obs.ids is None or np.asarray(obs.points).shape != (len(obs.ids), 2)):
        _fail(cls, f"points must be (N, 2) with N ids, got {np.asarray(obs.points).shape} and {obs.ids}")


def check_camera_projection(kind: str, cls) -> None:
    """A simulated camera: points ahead are seen with their ids; points behind are missing; pinhole rays hold."""
    cam = _build(cls)
    w, h = cam.image_size
    cam.reseed(0)
    obs = cam.render(np.eye(4), Scene(_CHECK_POINTS, ids=_CHECK_IDS))
    if not isinstance(obs, Observation):
        _fail(cls, f"render() must return an Observation, got {type(obs).__name__}")
    if obs.points is not None:
        P = np.asarray(obs.points)
        if P.shape != (4, 2) or obs.ids is None or list(obs.ids) != [7, 3, 5, 9]:
            _fail(cls, f"points must be (N, 2) with the scene's ids, got {P.shape} and {obs.ids}")
        if not np.all(np.isfinite(P[:3])):
            _fail(cls, f"points in front of the camera were reported missing: {P[:3]}")
        if np.any(np.isfinite(P[3])):
            _fail(cls, f"a point behind the camera was reported at {P[3]}")
        if np.any(P[:3] < 0) or np.any(P[:3, 0] > w) or np.any(P[:3, 1] > h):
            _fail(cls, f"visible points lie outside the image: {P[:3]}")


def check_camera_deterministic(kind: str, cls) -> None:
    """A simulated camera: the same seed gives the same observation."""
    cam = _build(cls)
    scene = Scene(np.array([[0.0, 0.0, 1.0], [0.05, -0.03, 1.2], [-0.04, 0.02, 0.9]]))
    out = []
    for _ in range(2):
        cam.reseed(123)
        obs = cam.render(np.eye(4), scene)
        out.append(obs.points if obs.points is not None else obs.image)
    if not np.array_equal(np.asarray(out[0]), np.asarray(out[1]), equal_nan=True):
        _fail(cls, "two observations after reseed(123) differ")


# ----------------------------------------------------------------- extractors


def check_extractor_output(kind: str, cls) -> None:
    """Image points with ids; missing flagged and NaN; an empty observation is a clear error."""
    ext = _build(cls)
    ext.reset()
    points = np.array([[100.0, 200.0], [np.nan, np.nan], [640.5, 480.25]])
    image = np.zeros((1000, 1000), dtype=np.uint8)
    obs = Observation(image_size=(1000, 1000), points=points, ids=np.array([4, 5, 6]), image=image)
    out = ext.extract(obs)
    if not isinstance(out, ImagePoints):
        _fail(cls, f"extract() must return ImagePoints, got {type(out).__name__}")
    if not np.array_equal(np.isnan(out.xy).any(axis=1), out.missing):
        _fail(cls, "missing points must be exactly the NaN rows")
    if not set(out.ids.tolist()) <= {4, 5, 6}:
        _fail(cls, f"returned ids {out.ids} that are not in the observation")
    try:
        ext.extract(Observation(image_size=(1000, 1000)))
    except (ValueError, UvservoError):
        pass
    else:
        _fail(cls, "accepted an observation with neither points nor image")


# ----------------------------------------------------------------- features


def _feature_at(feature, views, T) -> np.ndarray:
    pts = project_points(views["K"], T, views["X"])
    return feature.compute(views["initial"], pts, views["desired"])


def check_feature_goal(kind: str, cls) -> None:
    """``start`` gives a finite s_desired; s of the current view has its shape and
    equals s_desired when the current view is the desired one."""
    v = synthetic_views()
    f = _build(cls)
    s_d = np.asarray(f.start(v["initial"], v["desired"], v["auxiliary"]))
    if s_d.ndim != 1 or s_d.size == 0 or not np.all(np.isfinite(s_d)):
        _fail(cls, f"start() must return a finite (M,) vector, got {s_d!r}")
    s = np.asarray(f.compute(v["initial"], v["current"], v["desired"]))
    if s.shape != s_d.shape or not np.all(np.isfinite(s)):
        _fail(cls, f"compute() returned shape {s.shape} (expected {s_d.shape}) or non-finite values")
    if np.linalg.norm(s - s_d) < 1e-9 * max(1.0, np.linalg.norm(s_d)):
        _fail(cls, "the current view gives the same features as the desired view")
    # approach the goal: s must tend to s_desired
    errors = []
    for a in (0.9, 0.99, 0.999):
        T = make_transform(euler_xyz_deg([-10 * a, 8 * a, 25 * a]), np.array([0.06, -0.04, 0.12]) * a)
        errors.append(np.linalg.norm(_feature_at(f, v, T) - s_d))
    if not (errors[2] < errors[1] < errors[0]) or errors[2] > 0.05 * np.linalg.norm(s - s_d):
        _fail(cls, f"s does not approach s_desired as the camera approaches the goal: errors {errors}")


def check_feature_continuity(kind: str, cls) -> None:
    """A small camera motion changes s a little (no jumps of scale or sign)."""
    v = synthetic_views()
    f = _build(cls)
    s_d = f.start(v["initial"], v["desired"], v["auxiliary"])
    prev = None
    worst = 0.0
    for t in np.linspace(0.0, 1.0, 41)[:-1]:
        T = make_transform(euler_xyz_deg([-10 * t, 8 * t, 25 * t]), np.array([0.06, -0.04, 0.12]) * t)
        s = _feature_at(f, v, T)
        if prev is not None:
            worst = max(worst, np.linalg.norm(s - prev))
        prev = s
    span = np.linalg.norm(_feature_at(f, v, np.eye(4)) - s_d)
    if worst > 0.25 * span:
        _fail(cls, f"s jumps by {worst:.3g} between neighbouring views (start-to-goal distance {span:.3g})")


def check_feature_lost_points(kind: str, cls) -> None:
    """Missing points are a LostFeaturesError (or a DegenerateGeometryError), never garbage."""
    v = synthetic_views()
    f = _build(cls)
    f.start(v["initial"], v["desired"], v["auxiliary"])
    current = np.full_like(v["current"], np.nan)
    try:
        s = f.compute(v["initial"], current, v["desired"])
    except (LostFeaturesError, ServoFault):
        return
    _fail(cls, f"returned {s!r} for a view where every point is missing")


# ----------------------------------------------------------------- estimators


def _linear_plant(M: int, n: int, seed: int):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, n))
    b = rng.normal(size=M)
    return A, b, rng


def check_estimator_recovers_linear_map(kind: str, cls) -> None:
    """From samples of ``s = A q + b`` spanning joint space, J tends to A."""
    n, M = 6, 12
    A, b, rng = _linear_plant(M, n, 1)
    est = _build(cls)
    est.reset(n, M)
    q = rng.uniform(-0.2, 0.2, n)
    s = A @ q + b
    est.update(q, s)
    if est.needs_exploration(q):
        est.initialize(q, s, A + 0.3 * rng.normal(size=A.shape))
    for _ in range(300):
        q = q + rng.normal(scale=0.01, size=n)
        s = A @ q + b
        est.update(q, s)
        if est.needs_exploration(q):
            est.initialize(q, s, A + 0.3 * rng.normal(size=A.shape))
    J = np.asarray(est.jacobian(q))
    if J.shape != (M, n):
        _fail(cls, f"jacobian() must have shape ({M}, {n}), got {J.shape}")
    err = np.linalg.norm(J - A) / np.linalg.norm(A)
    if not err < 1e-2:
        _fail(cls, f"after 300 samples of a linear map the relative Jacobian error is {err:.3g} (expected < 1e-2)")


def check_estimator_reset(kind: str, cls) -> None:
    """reset() forgets: a second, different map is learnt from scratch."""
    n, M = 6, 8
    est = _build(cls)
    for seed in (2, 3):
        A, b, rng = _linear_plant(M, n, seed)
        est.reset(n, M)
        q = np.zeros(n)
        est.update(q, A @ q + b)
        if est.needs_exploration(q):
            est.initialize(q, A @ q + b, A.copy())
        for _ in range(100):
            q = q + rng.normal(scale=0.01, size=n)
            est.update(q, A @ q + b)
            if est.needs_exploration(q):
                est.initialize(q, A @ q + b, A.copy())
        err = np.linalg.norm(est.jacobian(q) - A) / np.linalg.norm(A)
        if not err < 1e-2:
            _fail(cls, f"after reset() the estimate of a new map has relative error {err:.3g}")


def check_estimator_rejects_bad_shapes(kind: str, cls) -> None:
    """Mis-shaped samples are a ValueError."""
    est = _build(cls)
    est.reset(6, 12)
    for q, s in ((np.zeros(5), np.zeros(12)), (np.zeros(6), np.zeros(11))):
        try:
            est.update(q, s)
        except ValueError:
            continue
        _fail(cls, f"accepted a sample with q {q.shape} and s {s.shape} after reset(6, 12)")


def check_analytic_estimator(kind: str, cls) -> None:
    """An analytic estimator (``analytic = True``) never asks for exploration, gives a finite ``J (M, n)``
    from its samples, and forgets them on reset(): the same samples give the same J in a new instance.

    It replaces the learning checks, since it computes J from its model
    rather than learning a map; it is fed 6 joints and 6 features.
    """
    n, M = 6, 6
    rng = np.random.default_rng(8)
    samples = [(rng.uniform(-0.5, 0.5, n), rng.normal(scale=0.1, size=M)) for _ in range(5)]
    first = _build(cls)

    def run(est) -> np.ndarray:
        est.reset(n, M)
        for q, s in samples:
            est.update(q, s)
            if est.needs_exploration(q):
                _fail(cls, f"is analytic but asked for exploratory motions at q = {q}")
        return np.asarray(est.jacobian(q), dtype=float)

    J = run(first)
    if J.shape != (M, n) or not np.all(np.isfinite(J)):
        _fail(cls, f"jacobian() must be a finite ({M}, {n}) array, got {J!r}")
    first.reset(n, M)
    first.update(*samples[0])  # a different history before the next reset
    again, fresh = run(first), run(_build(cls))
    if not (np.allclose(again, J) and np.allclose(fresh, J)):
        _fail(cls, "the same samples after reset() (or in a new instance) give a different Jacobian")


# ----------------------------------------------------------------- control laws


def check_control_zero_error(kind: str, cls) -> None:
    """No error, no motion."""
    law = _build(cls)
    law.reset()
    A, b, _ = _linear_plant(12, 6, 4)
    qdot = np.asarray(law.velocity(b, b.copy(), A, A))
    if qdot.shape != (6,) or not np.allclose(qdot, 0.0, atol=1e-12):
        _fail(cls, f"zero error gave velocity {qdot}")


def check_control_converges_on_linear_plant(kind: str, cls) -> None:
    """With the exact Jacobian of a linear plant the error falls to 1e-3 of its start."""
    law = _build(cls)
    law.reset()
    A, b, rng = _linear_plant(12, 6, 5)
    q_goal = rng.uniform(-0.3, 0.3, 6)
    s_d = A @ q_goal + b
    q = np.zeros(6)
    e0 = np.linalg.norm(A @ q + b - s_d)
    for _ in range(500):
        s = A @ q + b
        qdot = np.asarray(law.velocity(s, s_d, A, A))
        if qdot.shape != (6,) or not np.all(np.isfinite(qdot)):
            _fail(cls, f"returned {qdot!r}, expected a finite (6,) vector")
        q = q + 0.1 * qdot
    e = np.linalg.norm(A @ q + b - s_d)
    if not e < 1e-3 * e0:
        _fail(cls, f"on a linear plant with the exact Jacobian the error went from {e0:.3g} to {e:.3g}")


def check_control_rejects_bad_shapes(kind: str, cls) -> None:
    """Mismatched s, s_desired and J are a ValueError."""
    law = _build(cls)
    A, b, _ = _linear_plant(12, 6, 6)
    try:
        law.velocity(b, b[:-1], A, A)
    except ValueError:
        return
    _fail(cls, "accepted s and s_desired of different shapes")


_COMMON = [check_interface, check_config_model, check_default_construction, check_unknown_parameter_rejected]
_BY_KIND: dict[str, list[Check]] = {
    "robots": [
        check_robot_state,
        check_robot_velocity_integration,
        check_robot_rejects_bad_command,
        check_robot_joint_limit,
    ],
    "cameras": [check_camera_capture],
    "feature_extractors": [check_extractor_output],
    "projective_features": [check_feature_goal, check_feature_continuity, check_feature_lost_points],
    "jacobian_estimators": [
        check_estimator_recovers_linear_map,
        check_estimator_reset,
        check_estimator_rejects_bad_shapes,
    ],
    "control_laws": [
        check_control_zero_error,
        check_control_converges_on_linear_plant,
        check_control_rejects_bad_shapes,
    ],
}


#: checks of what only simulated components do, by the simulation interface they implement
_SIMULATED: list[tuple[type, list[Check]]] = [
    (SimulatedRobot, [check_simulated_robot_pose_and_ik]),
    (SimulatedCamera, [check_camera_projection, check_camera_deterministic]),
]


def component_checks(kind: str, cls: Any = None) -> list[Check]:
    """Every check that applies to components of ``kind`` (any spelling), and to ``cls`` when it is a simulated one."""
    try:
        kind = kind_of(kind).kind
    except UvservoError as err:
        raise ValueError(str(err)) from None
    klass = _class(_subject(cls)) if cls is not None else None
    extra = [c for base, checks in _SIMULATED if klass is not None and issubclass(klass, base) for c in checks]
    by_kind = _BY_KIND[kind]
    if kind == "jacobian_estimators" and getattr(klass, "analytic", False):
        by_kind = [check_analytic_estimator, check_estimator_rejects_bad_shapes]
    return _COMMON + by_kind + extra


def check_component(kind: str, component: Any) -> None:
    """Run every check of ``kind`` on ``component``; the first failure raises AssertionError.

    ``component``: a class, a ``(class, params)`` pair, or an instance.
    """
    subject = _subject(component)
    for check in component_checks(kind, subject):
        check(kind, subject)


_interface_failures: dict[tuple[str, type, str], str | None] = {}


def _after_interface(check: Check) -> Check:
    """``check``, skipped when the component failed :func:`check_interface` (reported once, by that check)."""

    def run(kind: str, component) -> None:
        import pytest

        subject = _subject(component)
        key = (kind, subject.cls, repr(sorted(subject.params.items())))
        if key not in _interface_failures:
            try:
                check_interface(kind, subject)
                _interface_failures[key] = None
            except AssertionError as err:
                _interface_failures[key] = str(err)
        if _interface_failures[key] is not None:
            pytest.skip(f"{subject.__name__} failed check_interface: {_interface_failures[key]}")
        check(kind, subject)

    run.__name__ = check.__name__
    run.__doc__ = check.__doc__
    return run


def registered_components(registry=None) -> list[tuple[str, str, type[Component]]]:
    """``(kind, name, cls)`` of every registered component (imports them)."""
    from uvservo.registry import default_registry

    reg = registry or default_registry()
    return [(kind, name, reg.load(kind, name)) for kind in INTERFACES for name in reg.names(kind)]


def parametrize_with_checks(components: Iterable[tuple[str, type]] | None = None):
    """A ``pytest.mark.parametrize`` over ``(kind, component, check)``.

    ``components`` is an iterable of ``(kind, cls)``; every registered
    component when omitted. Test ids read ``kind-ClassName-check_name``.
    """
    import pytest

    if components is None:
        components = [(kind, cls) for kind, _name, cls in registered_components()]
    params, ids = [], []
    for kind, component in components:
        subject = _subject(component)
        kind = kind_of(kind).kind
        for check in component_checks(kind, subject):
            wrapped = check if check is check_interface else _after_interface(check)
            params.append((kind, subject, wrapped))
            ids.append(f"{kind}-{subject.__name__}-{check.__name__}")
    return pytest.mark.parametrize("kind, component, check", params, ids=ids)
