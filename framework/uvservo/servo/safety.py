"""The fault path: whatever ends a run, the robot is stopped, fully, and the record says why.

- :func:`guarded` runs one phase of a run (teaching, the loop) and turns
  what ends it into the record's status: a :class:`~uvservo.errors.ServoFault`
  into its own status, Ctrl-C into ``interrupted``, any other exception of
  a component (``SystemExit`` included) into ``component_error`` with the
  traceback. A :class:`~uvservo.errors.ConfigError` is a mistake in the
  configuration, not a run's outcome: the robot is stopped and the error
  raised on.
- :func:`safe_stop` commands the stop. While ``robot.stop()`` runs, SIGINT,
  SIGTERM and SIGHUP wait: a stop is never cut short. They are delivered
  when it returns; the KeyboardInterrupt a handler then raises ends the run
  as ``interrupted`` and the record is still returned, its steps kept. A
  ``stop()`` that fails is recorded, and zero velocity is commanded through
  ``apply_velocity`` instead.
- :class:`~uvservo.errors.ComponentFault` (re-exported here): a component
  returned what its interface does not allow (a command of the wrong length,
  a NaN feature); the message says which component returned what, and what
  was expected.
"""

from __future__ import annotations

import logging
import signal
import threading
import traceback
from typing import Callable, Mapping, TypeVar

import numpy as np

from uvservo.errors import ComponentFault, ConfigError, ServoFault
from uvservo.interfaces import Robot
from uvservo.kinds import KINDS
from uvservo.record import ServoRecord

__all__ = ["guarded", "safe_stop", "deferred_signals", "ComponentFault", "check_roles", "describe_component"]

log = logging.getLogger("uvservo.servo")

T = TypeVar("T")

#: the signals that wait while the robot stops (those the platform has)
_DEFERRED = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))

#: role -> (interface, label), from the table of kinds
_ROLES = {k.table: (k.interface, k.label) for k in KINDS}


def check_roles(owner: str, **parts) -> None:
    """Raise ConfigError unless every part implements its role's interface (the kinds' table)."""
    for role, obj in parts.items():
        interface = _ROLES[role][0]
        if not isinstance(obj, interface):
            raise ConfigError(f"{owner} {role} must be a uvservo.interfaces.{interface.__name__}, got {type(obj).__name__}")


def describe_component(role: str, obj: object, name: str | None = None) -> str:
    """``"the control law 'proportional' (ProportionalControlLaw)"``: a component as messages name it."""
    label = _ROLES[role][1] if role in _ROLES else role
    cls = type(obj).__name__
    return f"the {label} '{name}' ({cls})" if name and name != cls else f"the {label} {cls}"


class deferred_signals:
    """A block during which SIGINT, SIGTERM and SIGHUP are noted instead of acted on.

    Only in the main thread (the only one Python delivers signals to), and
    only for signals with a handler: a Python callable (SIGINT's default
    raises KeyboardInterrupt) or the default action (the process ends), which
    is taken after the block. Ignored signals stay ignored. :meth:`deliver`
    hands the noted signals on, in order, once the block is over.
    """

    def __init__(self) -> None:
        self.caught: list[int] = []
        self._previous: dict[int, object] = {}

    def __enter__(self) -> "deferred_signals":
        if threading.current_thread() is threading.main_thread():
            for s in _DEFERRED:
                handler = signal.getsignal(s)
                if callable(handler) or handler == signal.SIG_DFL:
                    self._previous[s] = signal.signal(s, self._note)
        return self

    def _note(self, signum: int, frame) -> None:
        self.caught.append(signum)

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def deliver(self) -> None:
        """Act on the noted signals as their handlers would have; a handler's exception propagates."""
        caught, self.caught = self.caught, []
        for s in caught:
            handler = self._previous.get(s)
            if callable(handler):
                handler(s, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(s)  # the handler is restored: the default action, now


def guarded(
    record: ServoRecord,
    robot: Robot,
    fn: Callable[[], T],
    during: str | None = None,
    stop: bool = False,
    components: Mapping[str, object] | None = None,
) -> tuple[bool, T | None]:
    """Run ``fn()``; on a fault, Ctrl-C or a component's unexpected error, stop the robot and record why.

    Returns ``(True, value)`` on success (the robot stopped too when
    ``stop``) and ``(False, None)`` when the run ended; ``record.status``
    then says why (``component_error`` with the traceback for an unexpected
    exception or ``SystemExit``). ``during`` names the phase in the reason
    (e.g. ``"teaching"``); ``components`` (role -> component) lets the
    reason name the component an exception came from.

    Raises
    ------
    ConfigError
        Raised by ``fn`` (a component finding its parameters do not fit the
        run, say); raised on after the robot is stopped.
    """
    try:
        value = fn()
    except BaseException as exc:  # noqa: BLE001 - every way out stops the robot
        try:
            _end(record, robot, exc, during, components)
        except KeyboardInterrupt:  # a signal before the fault path had deferred them: stop again
            _end(record, robot, KeyboardInterrupt(), during, components)
        if isinstance(exc, ConfigError) or not isinstance(exc, (Exception, KeyboardInterrupt, SystemExit)):
            raise
        return False, None
    if stop:
        safe_stop(robot, record)
    return True, value


def _end(record: ServoRecord, robot: Robot, exc: BaseException, during: str | None, components) -> None:
    """Record why the run ends and stop the robot, with signals waiting until the stop is done."""
    with deferred_signals() as deferred:
        try:
            _note_fault(record, exc, during, components)
        finally:
            _stop(robot, record)
    _deliver(deferred, record)


def _note_fault(record: ServoRecord, exc: BaseException, during: str | None, components) -> None:
    prefix = f"{during}: " if during else ""
    if isinstance(exc, ServoFault):
        record.status, record.reason = exc.status, f"{prefix}{exc}"
    elif isinstance(exc, KeyboardInterrupt):
        record.status, record.reason = "interrupted", "interrupted by the user" + (f" while {during}" if during else "")
    elif isinstance(exc, ConfigError):
        record.status, record.reason = "component_error", f"{prefix}ConfigError: {exc}"
    elif isinstance(exc, (Exception, SystemExit)):  # a component's bug must not lose the record
        where = _raised_in(exc, components)
        record.status = "component_error"
        record.reason = f"{prefix}{type(exc).__name__}: {exc}" + (f" (raised in {where})" if where else "")
        record.traceback = "".join(traceback.format_exception(exc))
        log.error("component error%s", f" while {during}" if during else "", exc_info=exc)


def _raised_in(exc: BaseException, components) -> str:
    """``"the projective feature Buggy.compute"``: the innermost method of a component in ``exc``'s traceback."""
    if not components:
        return ""
    by_id = {id(obj): (role, obj) for role, obj in components.items()}
    found = ""
    tb = exc.__traceback__
    while tb is not None:
        owner = tb.tb_frame.f_locals.get("self")
        if owner is not None and id(owner) in by_id:
            role, obj = by_id[id(owner)]
            found = f"{describe_component(role, obj)}.{tb.tb_frame.f_code.co_name}"
        tb = tb.tb_next
    return found


def safe_stop(robot: Robot, record: ServoRecord) -> None:
    """Command the stop; signals wait until it is done, and a robot that fails to stop is recorded, not raised."""
    with deferred_signals() as deferred:
        _stop(robot, record)
    _deliver(deferred, record)


def _stop(robot: Robot, record: ServoRecord) -> None:
    try:
        robot.stop()
        return
    except BaseException as err:  # noqa: BLE001 - whatever stop() raises, the robot must still stop
        record.reason += f"; stopping the robot failed: {type(err).__name__}: {err}"
        log.error("robot.stop() failed", exc_info=err)
    if type(robot).stop is Robot.stop:
        return  # the failing stop was zero velocity already
    try:
        robot.apply_velocity(np.zeros(robot.n_joints), 0.0)
        record.reason += "; zero velocity was commanded instead"
    except BaseException as err:  # noqa: BLE001
        record.reason += f"; commanding zero velocity failed too: {type(err).__name__}: {err}"
        log.error("commanding zero velocity failed", exc_info=err)


def _deliver(deferred: deferred_signals, record: ServoRecord) -> None:
    """Hand on the signals that waited for the stop; an interruption they cause ends the run, record kept."""
    if not deferred.caught:
        return
    try:
        deferred.deliver()
    except KeyboardInterrupt:
        note = "interrupted by the user while the robot stopped (the stop was completed first)"
        if record.status == "interrupted":
            return
        ended = f"{record.status}: {record.reason}" if record.reason else record.status
        record.status, record.reason = "interrupted", f"{note}; the run had ended: {ended}"
