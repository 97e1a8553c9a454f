"""``uvservo teach`` and ``uvservo servo``: teach once at the goal, then servo to it from anywhere.

- ``uvservo teach CONFIG --out TEACHING``: the robot stands at the goal. The
  image noise is measured there, then the goal's view, the auxiliary views
  and the exploratory samples are taken by small moves about it, and the
  teaching is written (:mod:`uvservo.teaching`). The robot ends where it
  began.
- ``uvservo servo CONFIG --teaching TEACHING --out RUN``: from wherever the
  robot stands, the start view is taken and the loop servos to the taught
  goal; ``RUN`` holds ``summary.json`` and ``record.npz`` as ``uvservo run``
  writes them (``uvservo plot RUN`` draws them). A teaching whose taught
  part differs from CONFIG is refused before anything moves.

Both take ``--set KEY=VALUE``, ``--confirm`` (ask on the terminal before
every motion the servo starts on its own; without a terminal every motion is
refused) and ``--overwrite``. They work with any components. Simulated ones
stand in for an arm and a camera: the target is placed once as CONFIG's
``[scenario]`` says, in front of the camera at the robot's default start
(the lab's fixed set-up), and the loop reaches them only through
:class:`~uvservo.interfaces.Robot` and :class:`~uvservo.interfaces.Camera`,
never the simulation's world or truth. Where a simulated robot stands is its
``robot.q_start_rad``.

Exit codes are those of ``uvservo run``: 0 converged (``teach``: taught), 1
not converged or interrupted, 2 a bad config, teaching or usage, 3 a
component error, 4 the results could not all be written.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from typing import Any, Callable

__all__ = ["add_commands", "terminal_confirm"]

from uvservo.exits import EXIT_COMPONENT_ERROR, EXIT_NOT_CONVERGED, run_exit_code
from uvservo.exits import EXIT_CONVERGED as EXIT_DONE
from uvservo.exits import say as _say


def add_commands(subparsers) -> None:
    """Add ``teach`` and ``servo`` to an argparse ``subparsers`` (``parser.add_subparsers()``).

    Each sets ``func(args, interrupts)``, as the other commands of :mod:`uvservo.cli` do;
    ``interrupts`` may be None.
    """
    p = subparsers.add_parser("teach", help="teach the goal where the robot stands; write a teaching for 'servo'")
    p.add_argument("config", help="pipeline TOML file")
    p.add_argument("--out", required=True, metavar="TEACHING", help="the teaching's directory (a new or empty one)")
    _common(p)
    p.set_defaults(func=cmd_teach)
    p = subparsers.add_parser("servo", help="servo from where the robot stands to the goal of a teaching")
    p.add_argument("config", help="pipeline TOML file (the one taught with; the loop's settings may differ)")
    p.add_argument("--teaching", required=True, metavar="TEACHING", help="a directory written by 'uvservo teach'")
    p.add_argument("--out", required=True, metavar="RUN", help="write summary.json and record.npz here")
    _common(p)
    p.set_defaults(func=cmd_servo)


def _common(p) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.add_argument("--confirm", action="store_true",
                   help="ask on the terminal before every motion the servo starts on its own (no terminal: refuse)")
    p.add_argument("--overwrite", action="store_true", help="replace the contents of an --out directory that holds files")


def terminal_confirm(description: str, stdin=None, stderr=None) -> bool:
    """Ask ``Move? [y/N]`` on the terminal; True only for y or yes. Without a terminal on stdin: False, said on stderr."""
    stdin, stderr = stdin or sys.stdin, stderr or sys.stderr
    try:
        interactive = stdin.isatty()
    except (AttributeError, ValueError, OSError):
        interactive = False
    if not interactive:
        print(f"uvservo: refused (--confirm and no terminal to ask): {description}", file=stderr, flush=True)
        return False
    print(f"uvservo: {description}. Move? [y/N] ", end="", file=stderr, flush=True)
    answer = stdin.readline()
    return answer.strip().lower() in ("y", "yes")


def _phase(interrupts, name: str) -> None:
    if interrupts is not None:
        interrupts.phase = name


class _Setup:
    """The pipeline, the components as hardware shows them, and the servo over them."""

    def __init__(self, args, confirm: Callable[[str], bool] | None):
        from uvservo.config import load_config
        from uvservo.pipeline import Pipeline

        self.config = load_config(args.config, args.set)
        self.pipeline = Pipeline.from_config(self.config)
        try:
            self.resolved = self.pipeline.resolved_config()
            self.robot, self.camera = _hardware_view(self.pipeline, self.config)
        except BaseException:
            self.pipeline.close()
            raise
        self.confirm = confirm

    def servo(self):
        from uvservo.servo import Servo

        p = self.pipeline
        return Servo(self.robot, self.camera, p.extractor, p.feature, p.estimator, p.control, p.run_config,
                     config=self.resolved, names=p.names, confirm=self.confirm)


def _hardware_view(pipeline, config) -> tuple[Any, Any]:
    """The robot and camera as the loop may see them: for simulated ones, objects with the hardware interfaces alone.

    A simulated camera is attached to a stand-in world: the target placed as
    ``[scenario]`` says in front of the camera at the robot's default start
    (its config's default ``q_start_rad``), whatever start it was given.
    """
    from uvservo.sim import SimulatedCamera, SimulatedRobot, World, scenario_target

    robot, camera = pipeline.robot, pipeline.camera
    if not isinstance(robot, SimulatedRobot) and not isinstance(camera, SimulatedCamera):
        return robot, camera
    if not (isinstance(robot, SimulatedRobot) and isinstance(camera, SimulatedCamera)):
        from uvservo.errors import ConfigError

        raise ConfigError("a simulated camera needs a simulated robot to carry it, and a simulated robot a simulated "
                          f"camera (got {type(robot).__name__} and {type(camera).__name__})")
    if config.scenario.mount != "eye-in-hand":
        from uvservo.errors import ConfigError

        raise ConfigError(f"scenario.mount = {config.scenario.mount!r}: teach and servo stand a simulated target only "
                          "before a camera the robot carries ('eye-in-hand'); run an eye-to-hand scenario with "
                          "'uvservo run', or give real components")
    fields = type(robot.config).model_fields
    reference = robot
    if "q_start_rad" in fields and robot.config.q_start_rad != fields["q_start_rad"].default:
        reference = type(robot)(robot.config.model_copy(update={"q_start_rad": fields["q_start_rad"].default}))
        reference.reset(reference.q_start)
    T_world_cam0 = reference.camera_pose() if reference is not robot else _pose_at(robot, robot.q_start)
    target = scenario_target(config.scenario)  # the markers' points, or a tag target with what draws it
    scene = target.scene(T_world_cam0 @ target.T_cam0_target)
    World(robot, camera, scene)  # the camera renders the target from wherever the robot stands
    camera.reseed(pipeline.run_config.seed)
    HardwareRobot, HardwareCamera = _hardware_classes()
    return HardwareRobot(robot), HardwareCamera(camera)


def _pose_at(robot, q):
    """The camera pose of ``robot`` at ``q``, the robot left where it stood."""
    here = robot.q
    robot.reset(q)
    try:
        return robot.camera_pose()
    finally:
        robot.reset(here)


@functools.cache
def _hardware_classes():
    """The classes of :func:`_hardware_view` (built once, at first use: the module imports no uvservo at import)."""
    from uvservo.component import ComponentConfig
    from uvservo.interfaces import Camera, Robot

    class Through:
        """A component that forwards to the simulated one it wraps, through the interface alone."""

        Config = ComponentConfig

        def __init__(self, inner):
            super().__init__()
            self._inner = inner

    class HardwareRobot(Through, Robot):
        """A robot reached through its hardware interface alone (joints in, velocities out)."""

        @property
        def n_joints(self):
            return self._inner.n_joints

        @property
        def joint_limits(self):
            return self._inner.joint_limits

        @property
        def q(self):
            return self._inner.q

        def apply_velocity(self, qdot, dt):
            self._inner.apply_velocity(qdot, dt)

        def stop(self):
            self._inner.stop()

    class HardwareCamera(Through, Camera):
        """A camera reached through capture alone."""

        @property
        def image_size(self):
            return self._inner.image_size

        def capture(self):
            return self._inner.capture()

    return HardwareRobot, HardwareCamera


def _confirm_of(args) -> Callable[[str], bool] | None:
    return terminal_confirm if args.confirm else None


def _exit_of(status: str) -> int:
    if status == "component_error":
        return EXIT_COMPONENT_ERROR
    return EXIT_DONE if status == "converged" else EXIT_NOT_CONVERGED


@contextlib.contextmanager
def _session(args, interrupts, banner: str, check=None):
    """The pipeline built (and closed on every exit), the output staged (discarded unless committed), the servo.

    Yields ``(setup, output, servo, record)``: ``record`` is the record of a
    run that ends while teaching. ``check(resolved)`` runs before anything
    is staged (a teaching that does not fit the config is refused there).
    """
    from uvservo.output import OutputDir
    from uvservo.record import ServoRecord

    _phase(interrupts, "setup")
    setup = _Setup(args, _confirm_of(args))
    with setup.pipeline:
        if check is not None:
            check(setup.resolved)
        output = OutputDir(args.out, overwrite=args.overwrite)
        try:
            servo = setup.servo()
            record = ServoRecord(config=setup.resolved)
            _say(banner)
            _phase(interrupts, "running")
            yield setup, output, servo, record
        finally:
            if not output.committed:
                output.discard()


def cmd_teach(args, interrupts=None) -> int:
    """``uvservo teach``: record the goal where the robot stands and write the teaching."""
    from uvservo.servo import guarded
    from uvservo.teaching import save_teaching

    with _session(args, interrupts, f"uvservo teach {args.config}: teaching the goal where the robot stands") as (
        setup, output, servo, record,
    ):
        ok, recording = guarded(record, setup.robot, servo.record_goal, "teaching", stop=True,
                                components=servo.components)
        if interrupts is not None:
            interrupts.hold()
        if not ok:
            _say(f"  status          {record.status}  ({record.reason})")
            if record.traceback:
                _say(record.traceback.rstrip(), err=True)
            return _exit_of(record.status) if record.status != "converged" else EXIT_NOT_CONVERGED
        _phase(interrupts, "writing")
        path = save_teaching(recording, output, setup.resolved)
    s = recording.settings
    _say(f"  taught          q_desired {[round(float(v), 6) for v in recording.q_desired]} rad")
    _say(f"  image noise     {s.noise_px:.3g} px (still frames {s.frame_noise_px:.3g} px); tolerance {s.tolerance_px:.3g} px")
    _say(f"  views           {len(recording.captures)} captures, {len(recording.auxiliary)} auxiliary views, "
         f"{len(recording.sample_q)} exploratory samples")
    _say(f"  wrote           {path}")
    return EXIT_DONE


def cmd_servo(args, interrupts=None) -> int:
    """``uvservo servo``: servo from where the robot stands to the taught goal; write the run's record."""
    import numpy as np

    from uvservo.errors import OutputError
    from uvservo.record import json_dumps
    from uvservo.servo import guarded
    from uvservo.teaching import check_teaching, load_teaching

    _phase(interrupts, "setup")
    loaded = load_teaching(args.teaching)
    with _session(args, interrupts, f"uvservo servo {args.config} --teaching {args.teaching}",
                  check=lambda resolved: check_teaching(loaded, resolved)) as (setup, output, servo, early):
        ok, teaching = guarded(early, setup.robot, lambda: servo.teaching_from(loaded.recording), "teaching",
                               components=servo.components)
        record = servo.run(teaching) if ok else early
        if interrupts is not None:
            interrupts.hold()
        _phase(interrupts, "writing")
        summary = record.summary()
        output.write("summary.json", json_dumps(summary) + "\n")
        if record.traceback:
            output.write("log.txt", record.traceback)
        output.write("record.npz", lambda f: np.savez_compressed(f, **record.arrays()))
        failure = None
        try:
            output.commit()
        except OutputError as err:
            failure = err
    _say(f"  status          {summary['status']}  ({summary['reason']})")
    _say(f"  iterations      {summary['iterations']}  (exploration episodes: {summary['explorations']})")
    error = summary["final_feature_error"]
    _say(f"  feature error   {'n/a' if error is None else format(error, '.3e')}")
    _say(f"  timing          {summary['timing']}")
    _say(f"  wrote           {output.target}")
    return run_exit_code(record.status, record.traceback, record.reason, failure)
