"""The servo loop: teach by showing, then close the loop on the features.

It sees the six components alone, through the interfaces real hardware
implements (joint angles in, velocities out, images in). Teaching happens
wherever the robot stands: whoever brought it there (a simulator's IK, a
person with a teach pendant) does not matter.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from uvservo.config import RunConfig
from uvservo.errors import LostFeaturesError
from uvservo.estimation.exploratory import jacobian_error
from uvservo.interfaces import ProjectiveFeature
from uvservo.record import ServoRecord

from .assembly import Assembly
from .blend import goal_jacobian_blend
from .contracts import command_fault, feature_fault, is_finite_vector
from .ending import ending_for
from .exploration import Explorer
from .latency import LatencyProbe, dithered_noise, latency_of, latency_text, stable_fraction
from .limits import Confirmation, MotionLimits, Watchdog
from .noise import Settings, pixel_noise, robust_mean
from .progress import Progress
from .safety import deferred_signals, guarded
from .safety import _deliver, _stop
from .schedule import goal_schedule
from .sensing import Sensing
from .stopping import StopRules
from .timing import PERIOD_BOUNDS, Period as _Period
from .taught import GoalRecording, RecordingRobot, RecordingSensing, ReplayRobot, ReplaySensing
from .taught_noise import taught_noise, with_pose_noise
from .triggers import EXPLORE, exploration_policy
from .whitening import FeatureWhitening

__all__ = ["Servo", "Teaching", "StartView", "GoalRecording"]

@dataclass(frozen=True)
class Teaching:
    """What teaching by showing gives the loop.

    ``q_start``, ``q_desired (n,)``: joint angles read where the start and the
    goal were shown; ``points_initial``, ``points_desired (N, 2)`` and the
    point ``ids (N,)``; ``s_desired (M,)``; ``J_desired (M, n)``, measured by
    exploratory motions at the goal (computed by an analytic estimator), in the loop's feature coordinates;
    ``settings``, resolved from the image noise measured at the start;
    ``whitening``, the change of feature coordinates the loop works in (None
    without noise); ``feature_noise (M,)``, the standard deviation of each
    feature of one frame in those coordinates; ``goal_samples``, the
    exploratory samples ``(q (K, n), s (K, M))`` taken about the goal.
    """

    q_start: np.ndarray
    q_desired: np.ndarray
    points_initial: np.ndarray
    points_desired: np.ndarray
    ids: np.ndarray
    s_desired: np.ndarray
    J_desired: np.ndarray
    settings: Settings
    feature_noise: np.ndarray
    goal_samples: tuple[np.ndarray, np.ndarray] | None = None
    whitening: FeatureWhitening | None = None
    s_desired_loop: np.ndarray | None = None
    #: the camera's latency and frame period measured at teaching (:meth:`LatencyProbe.as_dict`); None: the camera
    #: gives no timestamps
    latency: dict | None = None

    def loop_features(self, s: np.ndarray) -> np.ndarray:
        """``s (M,)`` in the loop's coordinates (whitened when noise was measured)."""
        return s if self.whitening is None else self.whitening(s)


@dataclass(frozen=True)
class StartView:
    """The start as shown: joint angles, the initial view, the still frames it was averaged from, and the settings
    resolved from the noise measured in them."""

    q: np.ndarray
    points: np.ndarray
    ids: np.ndarray
    frames: tuple[np.ndarray, ...]
    settings: Settings
    #: the latency measured (or taken from a recorded teaching); None: measured later, or no timestamps
    latency: LatencyProbe | None = None


class Servo(Assembly):
    """The loop over six components.

    Parameters
    ----------
    robot, camera, extractor, feature, estimator, control : components
        Instances of the six interfaces (:class:`~uvservo.servo.assembly.Assembly`).
    run : RunConfig, optional
        Loop settings (iterations, tolerance, teaching, exploration, ...).
    names : dict, optional
        Registry names of the components by role, for messages.
    config : dict, optional
        The resolved configuration the records of :meth:`run` carry
        (:meth:`uvservo.Pipeline.servo` gives every component's parameters,
        the scenario and the run settings); keyword only, as ``confirm`` is.
    confirm : callable, optional
        ``confirm(description) -> bool``, asked before every motion the servo
        starts on its own (the dithered views and the teaching moves, every
        exploration episode, the run itself), ``description`` one line saying
        what will move; anything but True stops the robot and ends the run
        with the status ``declined``. None: nothing is asked.

    Use it as on hardware: stand the robot at the start and call
    :meth:`teach_start`; bring it to the goal and call :meth:`teach_goal`;
    bring it back and call :meth:`run`.
    """

    def __init__(self, *components: Any, config: dict[str, Any] | None = None,
                 confirm: Callable[[str], bool] | None = None, **settings: Any):
        super().__init__(*components, **settings)
        self.config = config
        rc = self.run_config
        self.limits = MotionLimits(rc, self.robot.n_joints)
        self.watchdog = Watchdog(rc.watchdog_s) if rc.watchdog_s is not None else None
        self.confirm = Confirmation(confirm)
        self.sensing = Sensing(self.camera, self.extractor, self.watchdog)
        self.explorer = Explorer(self.robot, rc, self.limits, self.watchdog)
        self.explorer.on_move = self.sensing.moved

    # ------------------------------------------------------------ teaching
    def teach_start(self) -> StartView:
        """Take the initial view where the robot stands and measure the image noise; starts a run.

        ``run.noise_frames`` still frames give the noise; the settings left at
        their defaults follow from it; ``teach_frames`` of them (more are taken
        if needed) are averaged into the initial view.
        """
        rc = self.run_config
        self.sensing.reset()
        self.control.reset()
        self.explorer.travel_rad = 0.0
        if self.watchdog is not None:
            self.watchdog.reset()
        frames = self.sensing.frames(max(rc.noise_frames, 1))
        frame_noise = pixel_noise(frames) if rc.noise_frames >= 2 else 0.0
        if rc.noise_dither_pairs == 0:
            self.sensing.start_probe(frames)  # the latency, at the first motion from here
        else:
            self.sensing.probe = None
        dithered = self._dither_noise(robust_mean(frames))
        settings = Settings.resolve(rc, with_pose_noise(frame_noise, dithered), len(frames[0]), frame_noise)
        frames += self.sensing.frames(max(0, settings.teach_frames - len(frames)))
        points = robust_mean(frames[: settings.teach_frames])
        _check_visible(points, self.sensing.ids, "initial")
        self.explorer.step_rad, self.explorer.frames = settings.exploration_step_rad, settings.exploration_frames
        return StartView(self.robot.q, points, self.sensing.ids, tuple(frames), settings)

    def _dither_noise(self, still: np.ndarray) -> float:
        """Image noise seen in views at opposite small displacements about the ``still (N, 2)`` view (0: none)."""
        rc = self.run_config
        if rc.noise_dither_pairs == 0:
            return 0.0
        self.confirm(f"dithered views: {rc.noise_dither_pairs} pairs of opposite joint displacements of about "
                     f"{rc.noise_dither_rad:g} rad (rms) about where the robot stands, and back")
        return dithered_noise(self.explorer, self.sensing, rc.noise_dither_pairs, rc.noise_dither_rad, rc.seed, still)

    def teach_goal(self, start: StartView) -> Teaching:
        """Take the desired view where the robot stands, the auxiliary views about it, and ``J_desired``."""
        self.sensing.moved(by_hand=True)  # the robot was brought here: a view captured after it stood still
        return self._teach_goal(start, self.robot, self.sensing, self.explorer, self.confirm)

    def record_goal(self) -> GoalRecording:
        """Teach where the robot stands, the goal, for servo runs from any start (:mod:`uvservo.servo.taught`).

        Measures the image noise here (still frames, dithered views), then
        makes the goal's teaching motions (auxiliary views, exploratory
        motions) keeping every joint reading and capture. Ends where it began.
        """
        start = self.teach_start()
        settings = start.settings
        robot, sensing = RecordingRobot(self.robot), RecordingSensing(self.sensing)
        explorer = Explorer(robot, self.run_config, self.limits, self.watchdog)  # type: ignore[arg-type]
        explorer.on_move = self.sensing.moved
        explorer.step_rad, explorer.frames = settings.exploration_step_rad, settings.exploration_frames
        # the readings, motions and captures of teach_goal, in its order
        q_desired = robot.q
        points_desired = robust_mean(sensing.frames(settings.teach_frames))
        _check_visible(points_desired, sensing.ids, "desired")
        baseline = self.run_config.teach_baseline_rad
        if baseline > 0:
            self.confirm(f"auxiliary teaching views: each of {self.robot.n_joints} joints by {baseline:g} rad in turn "
                         "about the goal, and back")
        auxiliary = explorer.views(lambda: sensing.still_points(settings.teach_frames), baseline)
        samples: list[tuple[np.ndarray, np.ndarray]] = []
        if not self.estimator.analytic:
            self.confirm(self._exploration_text("J_desired at the goal"))
            explorer.jacobian(sensing.exploratory_points, on_sample=lambda q, s: samples.append((q, s)))
        n, N = self.robot.n_joints, len(sensing.ids)
        return GoalRecording(
            settings, q_desired, np.asarray(self.robot.joint_limits, dtype=float), np.asarray(sensing.ids),
            np.array(robot.reads).reshape(-1, n), np.array(sensing.captures).reshape(-1, N, 2),
            np.array(sensing.lost, dtype=bool), points_desired, np.array(auxiliary).reshape(-1, N, 2),
            np.array([q for q, _ in samples]).reshape(-1, n), np.array([p for _, p in samples]).reshape(-1, N, 2),
            {"frame_noise_px": settings.frame_noise_px, "noise_px": settings.noise_px},
            latency_of(self.sensing),
        )

    def teaching_from(self, recording: GoalRecording) -> Teaching:
        """The teaching of a run from where the robot stands to the goal of ``recording``; no motion.

        Takes the initial view here (the settings are those measured at the
        goal), then replays the goal's readings and captures through
        :meth:`teach_goal`'s own code.
        """
        rc, settings = self.run_config, recording.settings
        self.sensing.reset()
        self.sensing.ids = np.asarray(recording.ids)  # the taught point order
        self.control.reset()
        self.explorer.travel_rad = 0.0
        if self.watchdog is not None:
            self.watchdog.reset()
        timing = recording.timing or {}
        if timing.get("latency_frames"):
            # the latency measured at the goal: the arm was just brought here, and the first frames may show
            # where it stood before
            self.sensing.set_latency(int(timing["latency_frames"]))
            self.sensing.points()
            self.sensing.moved(by_hand=True)
        frames = self.sensing.frames(max(rc.noise_frames, 1))
        frames += self.sensing.frames(max(0, settings.teach_frames - len(frames)))
        points = robust_mean(frames[: settings.teach_frames])
        _check_visible(points, self.sensing.ids, "initial")
        self.explorer.step_rad, self.explorer.frames = settings.exploration_step_rad, settings.exploration_frames
        latency = None
        if timing.get("latency_frames") is not None:
            # measured at the goal's teaching, with the same camera
            self.sensing.set_latency(int(timing["latency_frames"]))
            latency = LatencyProbe(int(timing["latency_frames"]), self.sensing.period_s or timing.get("frame_period_s"),
                                   tuple(timing.get("probe_counts") or ()))
        start = StartView(self.robot.q, points, self.sensing.ids, tuple(frames), settings, latency)
        robot = ReplayRobot(recording)
        explorer = Explorer(robot, rc)  # type: ignore[arg-type]
        explorer.step_rad, explorer.frames = settings.exploration_step_rad, settings.exploration_frames
        return self._teach_goal(start, robot, ReplaySensing(recording), explorer, Confirmation(None))

    def _teach_goal(self, start: StartView, robot, sensing: Sensing, explorer: Explorer, confirm: Confirmation) -> Teaching:
        settings = start.settings
        still = lambda: sensing.still_points(settings.teach_frames)  # noqa: E731
        q_desired = robot.q
        desired_frames = sensing.frames(settings.teach_frames)
        points_desired = robust_mean(desired_frames)
        _check_visible(points_desired, sensing.ids, "desired")
        if getattr(sensing, "probe_pending", False):  # no motion at the start: the latency at the goal's first
            sensing.start_probe(desired_frames)
        baseline = self.run_config.teach_baseline_rad
        if baseline > 0:
            confirm(f"auxiliary teaching views: each of {robot.n_joints} joints by {baseline:g} rad in turn "
                    "about the goal, and back")
        auxiliary = explorer.views(still, baseline)
        feature = self.feature
        s_desired = np.asarray(feature.start(start.points, points_desired, auxiliary), dtype=float)
        if s_desired.ndim != 1 or not np.isfinite(s_desired).all():
            raise feature_fault(s_desired, ("M",), self.describe("feature"), "start")
        taught = taught_noise(feature, settings, start.points, start.frames, points_desired, desired_frames, s_desired,
                              self.run_config.seed, self.run_config.whiten_features and not self.estimator.analytic)
        whitening, s_goal_frames = taught.whitening, taught.s_goal_frames
        to_loop = (lambda s: s) if whitening is None else whitening
        goal_samples = None
        if self.estimator.analytic:  # J_desired from the calibrated model: no exploratory motions
            self.estimator.reset(robot.n_joints, s_desired.shape[0])
            self.estimator.update(q_desired, s_desired)
            J_desired = np.asarray(self.estimator.jacobian(q_desired), dtype=float)
        else:
            samples: list[tuple[np.ndarray, np.ndarray]] = []
            confirm(self._exploration_text("J_desired at the goal"))
            J_desired = explorer.jacobian(
                lambda: to_loop(self._checked(feature.compute(start.points, sensing.points(), points_desired), s_desired.shape)),
                on_sample=lambda q, s: samples.append((q, s)),
            )
            goal_samples = (np.array([q for q, _ in samples]), np.array([s for _, s in samples]))
        return Teaching(
            start.q, q_desired, start.points, points_desired, start.ids, s_desired, J_desired, settings, taught.noise,
            goal_samples, whitening, (s_goal_frames if whitening is None else whitening(s_goal_frames)),
            latency_of(self.sensing) if start.latency is None else start.latency.as_dict(),
        )

    def _exploration_text(self, what: str) -> str:
        step = self.explorer.step_rad
        return (f"exploratory motions for {what}: each of {self.robot.n_joints} joints by "
                f"{'+-' if self.run_config.exploration == 'central' else ''}{step:g} rad in turn, and back")

    def _checked(self, s, shape: tuple[int, ...]) -> np.ndarray:
        """``s`` when it is a finite feature vector of ``shape``; else the feature's fault."""
        if not is_finite_vector(s, shape[0]):
            raise feature_fault(s, shape, self.describe("feature"))
        return s

    # ------------------------------------------------------------ the loop
    def run(self, teaching: Teaching, on_step: Callable[[int, ServoRecord], None] | None = None) -> ServoRecord:
        """Servo from where the robot stands to the taught goal; the record of what the loop saw.

        The record is a new :class:`~uvservo.record.ServoRecord`, carrying
        :attr:`config`: the loop writes nothing else, and holds no ground
        truth. ``on_step(k, record)`` is called once per observed step,
        after sensing (a simulation records its ground truth there, in its
        own objects). Faults (lost points, degenerate geometry, a singular
        Jacobian, a joint limit) stop the robot with zero velocity and end
        the run with the matching status; Ctrl-C ends it as ``interrupted``;
        any other exception of a component (``SystemExit`` too), or a
        component returning what its interface does not allow, as
        ``component_error``, with the traceback in the record and the log.
        Whatever ends the run, the robot is stopped (signals wait while it
        stops) and the record is returned.

        Raises
        ------
        ConfigError
            A component found at the run's start that its parameters do not
            fit the run (e.g. one desired depth per point); the robot is
            stopped first.
        """
        record = ServoRecord(config=self.config)
        record.q_start, record.q_desired = teaching.q_start, teaching.q_desired
        record.points_initial, record.points_desired = teaching.points_initial, teaching.points_desired
        record.ids, record.s_desired = teaching.ids, teaching.s_desired
        record.noise_px = teaching.settings.noise_px
        record.settings = dataclasses.asdict(teaching.settings)
        if teaching.latency is not None:
            record.settings.update(teaching.latency)
        rc = self.run_config
        progress = Progress.on_terminal(rc.max_iterations, rc.progress, teaching.settings.settle_steps)
        ok = False

        def loop() -> None:
            self.confirm(f"servo from where the robot stands to the taught goal: at most {rc.max_iterations} "
                         f"commands of {rc.mode} control")
            self._loop(teaching, record, on_step, progress)

        try:
            ok = guarded(record, self.robot, loop, components=self.components)[0]
        finally:
            # the normal end's stop and the record's last entries; a signal waits until they are done
            with deferred_signals() as deferred:
                try:
                    if ok:
                        _stop(self.robot, record)
                finally:
                    if progress:
                        progress.done()
                    _align_steps(record, self.robot.n_joints, rc)
                    record.exploratory_travel_rad = self.explorer.travel_rad
            _deliver(deferred, record)
        return record

    def _loop(self, teaching: Teaching, record: ServoRecord, on_step, progress) -> None:
        rc, robot, feature, estimator, sensing = self.run_config, self.robot, self.feature, self.estimator, self.sensing
        p_i, p_d, s_d, J_d = teaching.points_initial, teaching.points_desired, teaching.s_desired, teaching.J_desired
        n = robot.n_joints
        limits = robot.joint_limits
        estimator.reset(n, s_d.shape[0])
        estimator.set_noise(teaching.feature_noise)
        if teaching.goal_samples is not None:
            # an interface method with a default; an estimator built on an older interface may lack it
            add_reference_samples = getattr(estimator, "add_reference_samples", None)
            if add_reference_samples is not None:
                add_reference_samples(*teaching.goal_samples)
        settings = teaching.settings
        stop = StopRules(rc, settings.tolerance_px, settings.settle_steps)
        analytic = estimator.analytic
        explore = exploration_policy(rc, analytic)
        blend = goal_jacobian_blend(rc, settings.frame_noise_px, analytic)
        ending = ending_for(settings)

        to_loop = teaching.loop_features

        def measure() -> np.ndarray:
            return to_loop(self._checked(feature.compute(p_i, sensing.points(), p_d), s_d.shape))

        goal = goal_schedule(feature, p_i, p_d, s_d, rc)
        # read once: neither changes during a run, and attribute reads add up at every step
        dt, control, explorer = rc.dt_s, self.control, self.explorer
        motion = self.limits if self.limits.active else None
        watchdog = self.watchdog
        period = _Period(rc, record) if rc.mode == "continuous" else None
        if period is None:
            record.timing = f"look-then-move: every command held for run.dt_s = {rc.dt_s:g} s"
        if watchdog is not None:
            watchdog.reset()
        # the robot was brought to the start: its first view is one captured after it stood still there
        sensing.history.clear()
        sensing.moved(by_hand=True)
        look_then_move = period is None
        # continuous: the robot moves while frames travel, so a view is paired with the joints of its capture;
        # looking then moving, every view is captured after the robot stopped, at the joints read now
        latency = sensing.latency_frames if teaching.latency is not None and not look_then_move else 0
        gain = getattr(getattr(control, "config", None), "gain", None)
        delay_cap = None
        if teaching.latency is not None:
            record.timing += "; " + latency_text(teaching.latency, look_then_move)
            if latency > 0 and isinstance(gain, (int, float)) and gain > 0:
                delay_cap = stable_fraction(latency) / float(gain)  # the longest period the gain may act over, s
                record.timing += (f"; commands scaled so that control.gain x period stays within "
                                  f"{stable_fraction(latency):.3g} (the fraction of the error a command may close "
                                  f"with {latency} frames of latency)")
        whitened = teaching.whitening is not None
        record_J, record_nu = rc.record_jacobian, rc.record_reference_jacobian
        s_desired_loop = teaching.s_desired_loop
        settled: tuple[str, str] | None = None

        def send(q: np.ndarray, qdot: np.ndarray, dt: float, t0: float) -> None:
            """Command ``qdot (n,)`` rad/s for ``dt`` s within the motion limits, and record the step begun at ``t0``."""
            if motion is not None:
                qdot = motion.command(q, qdot, dt)
            robot.apply_velocity(qdot, dt)
            if look_then_move:
                sensing.moved()
            if watchdog is not None:
                watchdog.advance(dt)
            record.qdot.append(qdot)
            record.iterations += 1
            record.step_time_s.append(time.perf_counter() - t0)
        for k in range(rc.max_iterations + 2):
            t0 = time.perf_counter()
            q = robot.q
            points = sensing.points()
            if latency:
                sensing.note_joints(q)
            if period is None:
                record.t_s.append(k * dt)
            else:
                dt = period.observe(k, sensing.last_observation.timestamp_s)
                record.t_s.append(period.t_s)
            record.q.append(q)
            record.points.append(points)
            if on_step is not None:
                on_step(k, record)
            s = feature.compute(p_i, points, p_d)
            record.inliers.append(feature.last_inliers)  # None: every visible point (filled in at the end)
            if not isinstance(s, np.ndarray) or s.shape != s_d.shape:
                raise feature_fault(s, s_d.shape, self.describe("feature"))
            e = s - s_d
            ee = float(e @ e)
            # e . e is finite exactly when s is (s_desired is), unless it overflows: then the elementwise test decides
            if not math.isfinite(ee) and not np.isfinite(s).all():
                raise feature_fault(s, s_d.shape, self.describe("feature"))
            record.s.append(s)
            record.error.append(e)
            enorm = math.sqrt(ee)
            s_target = goal.advance(points, s)
            record.s_goal.append(s_target)
            record.path_t.append(goal.t)
            if settled is not None:
                record.status, record.reason = settled
                return
            ending.observe(q)
            ended = stop.check(k, enorm, points, p_d, goal.done)
            if progress:
                progress.show(k, enorm, stop.image_error_px)
            if ended:
                final = ending.final_command(ended, q, dt)
                if final is None:
                    record.status, record.reason = ended
                    return
                qdot, settled = final
                send(q, qdot, dt, t0)
                continue
            s_loop = to_loop(s) if whitened else s
            # the joints when the frame was captured: with latency, those of a few readings ago
            q_seen = sensing.joints_at_capture(q) if latency else q
            estimator.update(q_seen, s_loop)
            decision = explore.decide(k, enorm, estimator, q, len(record.explorations))
            if decision is not None:
                if decision == EXPLORE:
                    self.confirm(self._exploration_text(f"an exploration episode at step {k}"))
                    J_r = explorer.jacobian(measure, on_sample=estimator.update)
                    estimator.initialize(q_seen, s_loop, J_r)
                    record.explorations.append(k)
                else:
                    record.declined_explorations.append(k)
            J = estimator.jacobian(q)
            if record_J:
                record.J.append(J)
            if record_nu:
                record.nu.append(jacobian_error(explorer.jacobian(measure, count=False), J))
            if goal.done and s_desired_loop is not None:
                target = s_desired_loop
            else:
                target = to_loop(s_target) if whitened else s_target
            if blend is not None and goal.done:
                J = blend(J, J_d, stop.image_error_px, stop.tolerance_px)
            qdot = control.velocity(s_loop, target, J, J_d)
            if not is_finite_vector(qdot, n):
                raise command_fault(qdot, n, self.describe("control"), "velocity", J, J_d, self.describe("estimator"))
            if delay_cap is not None and dt > delay_cap:
                qdot = qdot * (delay_cap / dt)
            qdot = control.constrain(q, qdot, limits, dt)
            if not is_finite_vector(qdot, n):
                raise command_fault(qdot, n, self.describe("control"), "constrain")
            send(q, qdot, dt, t0)


def _check_visible(points: np.ndarray, ids: np.ndarray, label: str) -> None:
    lost = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
    if lost.size:
        raise LostFeaturesError(f"target points {ids[lost].tolist()} are not visible in the {label} view")
    if len(points) == 0:
        raise LostFeaturesError(f"no target point was found in the {label} view")


def _align_steps(record: ServoRecord, n: int, rc: RunConfig) -> None:
    """Pad the per-step lists to one entry per observed step.

    The step that ended the run commanded zero velocity; values a step did
    not reach (features when it ended before computing them, the Jacobian and
    nu of the last step) are NaN.
    """
    steps = len(record.q)
    M = record.s_desired.shape[0] if record.s_desired is not None else 0
    nan = float("nan")
    pads = [(record.s, lambda: np.full(M, nan)), (record.s_goal, lambda: np.full(M, nan)),
            (record.error, lambda: np.full(M, nan)), (record.qdot, lambda: np.zeros(n)),
            (record.step_time_s, lambda: nan), (record.path_t, lambda: nan),
            (record.inliers, lambda: np.zeros(len(record.points[0]) if record.points else 0, dtype=bool))]
    if rc.record_jacobian:
        pads.append((record.J, lambda: np.full((M, n), nan)))
    if rc.record_reference_jacobian:
        pads.append((record.nu, lambda: nan))
    for values, fill in pads:
        while len(values) < steps:
            values.append(fill())
    for k, used in enumerate(record.inliers):
        if used is None:
            record.inliers[k] = np.isfinite(record.points[k]).all(axis=1)
