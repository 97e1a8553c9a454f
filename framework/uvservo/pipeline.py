"""A pipeline of six components and the simulated servo loop that runs it.

The harness (this module) places the target, teaches the desired view by
moving the robot there ("teach by showing"), and runs the loop. It reads the
true camera pose only to render observations and to evaluate; the feature,
estimator and control law see image points and joint angles alone.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from uvservo.config import COMPONENT_TABLES, PipelineConfig, RunConfig, ScenarioConfig, validate_params
from uvservo.errors import ConfigError, DegenerateGeometryError, LostFeaturesError, ServoFault, SingularJacobianError
from uvservo.interfaces import (
    INTERFACES,
    Camera,
    ControlLaw,
    FeatureExtractor,
    JacobianEstimator,
    ProjectiveFeature,
    Robot,
    Scene,
)
from uvservo.estimation.exploratory import jacobian_error
from uvservo.math.scenario import desired_camera_transform, target_points
from uvservo.math.transforms import transform_points
from uvservo.record import RunRecord

__all__ = ["Pipeline", "Teaching"]

#: pipeline role (config table) -> interface
_ROLES: dict[str, type] = {table: INTERFACES[kind] for table, kind in COMPONENT_TABLES.items()}


@dataclass(frozen=True)
class Teaching:
    """What the harness learned before the loop: the goal and how to see it.

    Poses are ground truth for evaluation; the loop's components get the
    image points, ``s_desired (M,)`` and ``J_desired (M, n)``.
    """

    q_desired: np.ndarray
    T_world_cam_desired: np.ndarray
    points_initial: np.ndarray
    points_desired: np.ndarray
    s_desired: np.ndarray
    J_desired: np.ndarray


class Pipeline:
    """Six components and how to run them.

    Parameters
    ----------
    robot, camera, extractor, feature, estimator, control : components
        Instances of the six interfaces.
    run : RunConfig, optional
        Loop settings (iterations, tolerance, seed, ...).
    names : dict, optional
        Registry names of the components, for the record.
    """

    def __init__(
        self,
        robot: Robot,
        camera: Camera,
        extractor: FeatureExtractor,
        feature: ProjectiveFeature,
        estimator: JacobianEstimator,
        control: ControlLaw,
        run: RunConfig | None = None,
        names: dict[str, str] | None = None,
    ):
        parts = dict(robot=robot, camera=camera, extractor=extractor, feature=feature, estimator=estimator, control=control)
        for role, obj in parts.items():
            if not isinstance(obj, _ROLES[role]):
                raise ConfigError(
                    f"Pipeline {role} must be a uvservo.interfaces.{_ROLES[role].__name__}, got {type(obj).__name__}"
                )
        self.robot, self.camera, self.extractor = robot, camera, extractor
        self.feature, self.estimator, self.control = feature, estimator, control
        self.run_config = run or RunConfig()
        self.names = names or _registered_names(parts)

    @classmethod
    def from_config(cls, config: PipelineConfig, registry=None) -> "Pipeline":
        """Build every component through the registry, validating its parameters."""
        from uvservo.registry import default_registry

        reg = registry or default_registry()
        parts = {}
        for table, kind in COMPONENT_TABLES.items():
            spec = getattr(config, table)
            component = reg.load(kind, spec.name)
            try:
                component_config = validate_params(component.Config, spec.params, table)
            except ConfigError as err:
                raise ConfigError(f"Invalid parameters of {kind[:-1].replace('_', ' ')} '{spec.name}':\n{err}") from None
            parts[table] = component(component_config)
        names = {table: getattr(config, table).name for table in COMPONENT_TABLES}
        return cls(**parts, run=config.run, names=names)

    def resolved_config(self, scenario: ScenarioConfig) -> dict[str, Any]:
        """Every component's full parameters (defaults included), scenario and run."""
        out: dict[str, Any] = {}
        for role in _ROLES:
            obj = getattr(self, role)
            out[role] = {"name": self.names.get(role, type(obj).__name__), **obj.config.model_dump(mode="json")}
        out["scenario"] = scenario.model_dump(mode="json")
        out["run"] = self.run_config.model_dump(mode="json")
        return out

    # ------------------------------------------------------------ sensing
    def _points(self, scene: Scene, T_world_cam: np.ndarray | None = None) -> np.ndarray:
        if T_world_cam is None:
            T_world_cam = self.robot.camera_pose()
        obs = self.camera.observe(T_world_cam, scene)
        return self.extractor.extract(obs).aligned(scene.ids)

    def _still_points(self, scene: Scene) -> np.ndarray:
        """Points averaged over ``run.teach_frames`` frames taken standing still."""
        frames = self.run_config.teach_frames
        if frames == 1:
            return self._points(scene)
        return np.mean([self._points(scene) for _ in range(frames)], axis=0)

    def _explore(self, measure: Callable[[], np.ndarray], feed: bool) -> np.ndarray:
        """Orthogonal exploratory motions (paper eq. 7-8) about the current q.

        Each joint moves by ``run.exploration_step_rad`` and back (forward
        differences, eq. 8) or to both sides (central differences), through
        the robot's velocity interface; ``measure()`` gives ``s`` at the
        current configuration. Joints near an upper limit explore downward.
        """
        robot, rc = self.robot, self.run_config
        delta, dt = rc.exploration_step_rad, rc.dt_s
        if rc.exploration_frames > 1:
            single = measure

            def measure():
                return np.mean([single() for _ in range(rc.exploration_frames)], axis=0)

        q0 = robot.q
        s0 = measure()
        n = robot.n_joints
        J = np.empty((s0.shape[0], n))
        upper = robot.joint_limits[:, 1]
        lower = robot.joint_limits[:, 0]
        central = rc.exploration == "central"
        for j in range(n):
            step = np.zeros(n)
            step[j] = delta if q0[j] + delta < upper[j] else -delta
            robot.apply_velocity(step / dt, dt)
            s_plus = measure()
            if feed:
                self.estimator.update(robot.q, s_plus)
            if central and q0[j] - abs(step[j]) > lower[j]:
                robot.apply_velocity(-2.0 * step / dt, dt)
                s_minus = measure()
                if feed:
                    self.estimator.update(robot.q, s_minus)
                J[:, j] = (s_plus - s_minus) / (2.0 * step[j])
                robot.apply_velocity(step / dt, dt)
            else:
                J[:, j] = (s_plus - s0) / step[j]
                robot.apply_velocity(-step / dt, dt)
        if not np.allclose(robot.q, q0, atol=1e-9):
            robot.reset(q0)
        if feed:
            self.estimator.update(robot.q, s0)
        return J

    def _auxiliary_views(self, scene: Scene, baseline: float) -> list[np.ndarray]:
        """Views after moving each joint by ``baseline`` from the current q (and back)."""
        robot = self.robot
        if baseline <= 0:
            return []
        q0 = robot.q
        upper = robot.joint_limits[:, 1]
        views = []
        for j in range(robot.n_joints):
            step = np.zeros(robot.n_joints)
            step[j] = baseline if q0[j] + baseline < upper[j] else -baseline
            robot.reset(q0 + step)
            pts = self._still_points(scene)
            if np.all(np.isfinite(pts)):
                views.append(pts)
        robot.reset(q0)
        return views

    # ------------------------------------------------------------ teaching
    def teach(self, scenario: ScenarioConfig, scene: Scene, T_world_cam0: np.ndarray) -> Teaching:
        """Show the robot the goal: solve IK, capture the desired view, measure J_desired."""
        robot, rc = self.robot, self.run_config
        q_start = robot.q
        points_cam0 = transform_points(np.linalg.inv(T_world_cam0), scene.points_world)
        T_cam0_camd = desired_camera_transform(scenario.rotation_deg, scenario.translation_m, scenario.pivot, points_cam0)
        T_world_camd = T_world_cam0 @ T_cam0_camd
        points_initial = self._still_points(scene)
        q_desired = robot.inverse_kinematics(T_world_camd, q_start)  # UnreachableError
        robot.reset(q_desired)
        points_desired = self._still_points(scene)
        for label, pts in (("initial", points_initial), ("desired", points_desired)):
            lost = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
            if lost.size:
                raise LostFeaturesError(f"target points {scene.ids[lost].tolist()} are not visible in the {label} view")
        auxiliary = self._auxiliary_views(scene, rc.teach_baseline_rad)
        s_desired = self.feature.start(points_initial, points_desired, auxiliary)
        J_desired = self._explore(lambda: self.feature.compute(points_initial, self._points(scene), points_desired), feed=False)
        robot.reset(q_start)
        return Teaching(q_desired, T_world_camd, points_initial, points_desired, s_desired, J_desired)

    # ------------------------------------------------------------ the loop
    def run(self, scenario: ScenarioConfig | None = None, scene: Scene | None = None) -> RunRecord:
        """Servo from the robot's start configuration to the scenario's goal.

        Faults (lost points, degenerate geometry, a singular Jacobian, a joint
        limit, an unreachable goal) stop the robot with zero velocity and end
        the run with the matching status; Ctrl-C ends it as ``interrupted``.
        """
        scenario = scenario or ScenarioConfig()
        rc = self.run_config
        robot = self.robot
        record = RunRecord(config=self.resolved_config(scenario))
        robot.reset(robot.q_start)
        self.camera.reset(rc.seed)
        self.extractor.reset()
        self.control.reset()
        T_world_cam0 = robot.camera_pose()
        if scene is None:
            scene = Scene(transform_points(T_world_cam0, target_points(scenario.points_m)))
        record.target_world = scene.points_world
        record.q_start = robot.q
        try:
            teaching = self.teach(scenario, scene, T_world_cam0)
        except ServoFault as fault:
            robot.stop()
            record.status, record.reason = fault.status, f"teaching: {fault}"
            return record
        except KeyboardInterrupt:
            robot.stop()
            record.status, record.reason = "interrupted", "interrupted by the user while teaching"
            return record
        record.q_desired = teaching.q_desired
        record.T_world_cam_desired = teaching.T_world_cam_desired
        record.points_initial = teaching.points_initial
        record.points_desired = teaching.points_desired
        record.s_desired = teaching.s_desired
        self._loop(scene, teaching, record)
        return record

    def _loop(self, scene: Scene, teaching: Teaching, record: RunRecord) -> None:
        rc, robot, feature, estimator = self.run_config, self.robot, self.feature, self.estimator
        p_i, p_d, s_d, J_d = teaching.points_initial, teaching.points_desired, teaching.s_desired, teaching.J_desired
        n = robot.n_joints
        limits = robot.joint_limits
        estimator.reset(n, s_d.shape[0])
        progress = _Progress(rc.max_iterations) if rc.progress and sys.stderr.isatty() else None
        within = 0
        e0 = None
        previous = np.inf
        try:
            goal = _PathGoal(feature, p_i, p_d, s_d, rc) if rc.path != "none" else None
            s_target = s_d if goal is None else goal.target
            for k in range(rc.max_iterations + 1):
                t0 = time.perf_counter()
                q = robot.q
                T_world_cam = robot.camera_pose()
                points = self._points(scene, T_world_cam)
                record.q.append(q)
                record.points.append(points)
                record.T_world_cam.append(T_world_cam)
                s = feature.compute(p_i, points, p_d)
                if s.shape != s_d.shape or not np.isfinite(s).all():
                    raise DegenerateGeometryError(
                        f"feature vector is not finite or changed shape (expected {s_d.shape}, got {s.shape})"
                    )
                e = s - s_d
                record.s.append(s)
                record.error.append(e)
                enorm = math.sqrt(float(e @ e))
                e0 = enorm if e0 is None else e0
                d = points - p_d
                pixel_error = float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))
                if progress:
                    progress.show(k, enorm, pixel_error)
                if goal is not None and not goal.done:
                    s_target = goal.advance(points, s)
                    record.path_t.append(goal.t)
                within = within + 1 if pixel_error <= rc.tolerance_px and (goal is None or goal.done) else 0
                if within >= rc.settle_steps:
                    record.status, record.reason = "converged", f"image error {pixel_error:.3g} px <= {rc.tolerance_px} px"
                    break
                if enorm > rc.diverge_factor * max(e0, 1e-300):
                    record.status = "diverged"
                    record.reason = f"feature error {enorm:.3g} exceeds {rc.diverge_factor} x its initial {e0:.3g}"
                    break
                if k == rc.max_iterations:
                    record.status = "max_iterations"
                    record.reason = f"not converged after {rc.max_iterations} iterations (image error {pixel_error:.3g} px)"
                    break
                estimator.update(q, s)
                grew = rc.explore_on_error_growth and k > 0 and enorm > previous
                previous = enorm
                if grew or estimator.needs_exploration(q):
                    J_r = self._explore(lambda: feature.compute(p_i, self._points(scene), p_d), feed=True)
                    estimator.initialize(q, s, J_r)
                    record.explorations.append(k)
                J = estimator.jacobian(q)
                if rc.record_reference_jacobian:
                    J_r = self._explore(lambda: feature.compute(p_i, self._points(scene), p_d), feed=False)
                    record.nu.append(jacobian_error(J_r, J))
                qdot = self.control.velocity(s, s_target, J, J_d)
                if qdot.shape == (n,) and np.isfinite(qdot).all():
                    qdot = self.control.constrain(q, qdot, limits, rc.dt_s)
                if qdot.shape != (n,) or not np.isfinite(qdot).all():
                    raise SingularJacobianError(f"the control law returned a non-finite or mis-shaped command {qdot!r}")
                robot.apply_velocity(qdot, rc.dt_s)
                record.qdot.append(qdot)
                record.iterations += 1
                record.step_time_s.append(time.perf_counter() - t0)
        except ServoFault as fault:
            record.status, record.reason = fault.status, str(fault)
        except KeyboardInterrupt:
            record.status, record.reason = "interrupted", "interrupted by the user"
        finally:
            robot.stop()
            if progress:
                progress.done()
        # the step that ended the run commanded zero velocity
        while len(record.qdot) < len(record.q):
            record.qdot.append(np.zeros(n))


def _registered_names(parts: dict[str, Any]) -> dict[str, str]:
    """Registry names of the components (class names for unregistered ones)."""
    from uvservo.config import COMPONENT_TABLES
    from uvservo.registry import default_registry

    reg = default_registry()
    return {role: reg.name_of(COMPONENT_TABLES[role], type(obj)) or type(obj).__name__ for role, obj in parts.items()}


class _PathGoal:
    """Intermediate goals along an image-space path (``run.path``).

    The goal is the feature vector of the virtual view ``x(t)``; ``t``
    advances by one step once every current point is within
    ``run.path_gate_px`` of the virtual view's, or once the error to the
    goal stops falling (a virtual view need not be exactly reachable); at
    ``t = 1`` the goal is ``s_desired`` itself.
    """

    def __init__(self, feature, initial, desired, s_desired, rc: RunConfig):
        from uvservo.math.planning import SimilarityPath

        self.feature, self.initial, self.desired, self.s_desired = feature, initial, desired, s_desired
        self.path = SimilarityPath(initial, desired)
        self.dt = 1.0 / self.path.steps_for(rc.path_step_px)
        self.gate_px = rc.path_gate_px
        self.t = 0.0
        self.view = self.path(0.0)
        self.target = self._features()
        self.last_error = np.inf

    @property
    def done(self) -> bool:
        return self.t >= 1.0

    def _features(self) -> np.ndarray:
        if self.done:
            return self.s_desired
        return self.feature.compute(self.initial, self.view, self.desired)

    def advance(self, points: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The goal for a view with ``points (N, 2)`` and features ``s (M,)``."""
        error = float(np.linalg.norm(s - self.target))
        stalled = error > 0.99 * self.last_error
        self.last_error = error
        if stalled or float(np.max(np.linalg.norm(points - self.view, axis=1))) <= self.gate_px:
            self.t = min(1.0, self.t + self.dt)
            self.view = self.path(self.t)
            self.target = self._features()
            self.last_error = np.inf
        return self.target


class _Progress:
    def __init__(self, total: int):
        self.total = total
        self.last = 0.0

    def show(self, k: int, enorm: float, pixel_error: float) -> None:
        now = time.monotonic()
        if now - self.last > 0.2:
            self.last = now
            sys.stderr.write(f"\r  step {k}/{self.total}  feature error {enorm:.3e}  image error {pixel_error:.3e} px   ")
            sys.stderr.flush()

    def done(self) -> None:
        sys.stderr.write("\n")
        sys.stderr.flush()
