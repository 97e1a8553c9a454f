"""Which checks apply to which component, and the two ways to run them: :func:`check_component` and pytest."""

from __future__ import annotations

from typing import Any, Callable, Iterable

from uvservo.errors import UvservoError
from uvservo.interfaces import Camera, ControlLaw, FeatureExtractor, JacobianEstimator, ProjectiveFeature, Robot
from uvservo.kinds import KINDS, Kind, kind_of
from uvservo.registry import default_registry
from uvservo.sim import SimulatedCamera, SimulatedRobot

from . import common, estimation, features, robots, sensing
from ._subject import MissingResourceError, Resources, Subject, subject

__all__ = ["CHECKS", "check_component", "check_id", "component_checks", "parametrize_with_checks", "registered_components"]

Check = Callable[[str, Any], None]

_COMMON: tuple[Check, ...] = (
    common.check_interface,
    common.check_config_model,
    common.check_default_construction,
    common.check_unknown_parameter_rejected,
    common.check_close,
)

#: the checks of each interface, beyond the common ones
_BY_INTERFACE: dict[type, tuple[Check, ...]] = {
    Robot: (
        robots.check_robot_state,
        robots.check_robot_velocity_integration,
        robots.check_robot_rejects_bad_command,
        robots.check_robot_joint_limits,
    ),
    Camera: (sensing.check_camera_capture,),
    FeatureExtractor: (sensing.check_extractor_output,),
    ProjectiveFeature: (features.check_feature_goal, features.check_feature_continuity, features.check_feature_lost_points),
    JacobianEstimator: (
        estimation.check_estimator_recovers_linear_map,
        estimation.check_estimator_reset,
        estimation.check_estimator_rejects_bad_shapes,
    ),
    ControlLaw: (
        estimation.check_control_zero_error,
        estimation.check_control_converges_on_linear_plant,
        estimation.check_control_rejects_bad_shapes,
        estimation.check_control_constrain,
    ),
}

#: the checks of an analytic estimator (``analytic = True``), which computes J rather than learning it
_ANALYTIC: tuple[Check, ...] = (estimation.check_analytic_estimator, estimation.check_estimator_rejects_bad_shapes)

#: checks of what only simulated components do, by the simulation interface they implement
_SIMULATED: tuple[tuple[type, tuple[Check, ...]], ...] = (
    (SimulatedRobot, (robots.check_simulated_robot_pose_and_ik,)),
    (SimulatedCamera, (sensing.check_camera_projection, sensing.check_camera_deterministic)),
)


def _table() -> dict[Kind, tuple[Check, ...]]:
    missing = [k.kind for k in KINDS if k.interface not in _BY_INTERFACE]
    if missing:
        raise RuntimeError(f"the conformance kit has no checks for the kind(s) {missing} (by their interfaces)")
    return {k: _COMMON + _BY_INTERFACE[k.interface] for k in KINDS}


#: every kind of :data:`uvservo.kinds.KINDS` -> the checks of its components (simulated and analytic ones get more)
CHECKS: dict[Kind, tuple[Check, ...]] = _table()


def _kind(kind) -> Kind:
    try:
        return kind_of(kind)
    except UvservoError as err:
        raise ValueError(str(err)) from None


def component_checks(kind: str | Kind, cls: Any = None) -> list[Check]:
    """Every check that applies to components of ``kind`` (any spelling), and to ``cls`` when it is a simulated
    or an analytic one."""
    k = _kind(kind)
    klass = subject(cls).cls if cls is not None else None
    checks = list(CHECKS[k])
    if k.interface is JacobianEstimator and getattr(klass, "analytic", False):
        checks = list(_COMMON) + list(_ANALYTIC)
    checks += [c for base, extra in _SIMULATED if klass is not None and issubclass(klass, base) for c in extra]
    return checks


def _run(check: Check, kind: str, target: Subject) -> None:
    try:
        check(kind, target)
    finally:
        target.close_built()


def check_component(kind: str | Kind, component: Any, *, resources: Resources = None) -> None:
    """Run every check of ``kind`` on ``component``; the first failure raises AssertionError.

    Parameters
    ----------
    kind : str or Kind
        Any spelling of the kind (``"jacobian_estimator"``, ``"estimator"``).
    component : class, (class, params) pair, or instance
    resources : mapping or callable, optional
        The runtime resources (a driver, a device handle) of a component that
        declares ``required_resources``, by name; a callable returns a fresh
        mapping for every component the checks build. Without them, such a
        component fails with an AssertionError naming what is missing.
    """
    k = _kind(kind)
    target = subject(component, resources)
    for check in component_checks(k, target):
        _run(check, k.kind, target)


_interface_failures: dict[tuple[str, type, str], str | None] = {}


def _under_pytest(check: Check) -> Check:
    """``check``, skipped when the component failed :func:`check_interface` (reported once, by that check) or
    needs a runtime resource the kit was not given (named in the skip)."""

    def run(kind: str, component) -> None:
        import pytest

        target = subject(component)
        missing = target.missing_resources()
        if missing:
            pytest.skip(
                f"{target.__name__} needs the runtime resource(s) {', '.join(map(repr, missing))}: pass "
                "resources={...} to parametrize_with_checks"
            )
        if check is not common.check_interface:
            key = (kind, target.cls, repr(sorted(target.params.items())))
            if key not in _interface_failures:
                try:
                    common.check_interface(kind, target)
                    _interface_failures[key] = None
                except AssertionError as err:
                    _interface_failures[key] = str(err)
            if _interface_failures[key] is not None:
                pytest.skip(f"{target.__name__} failed check_interface: {_interface_failures[key]}")
        try:
            _run(check, kind, target)
        except MissingResourceError as err:
            pytest.skip(str(err))

    run.__name__ = check.__name__
    run.__doc__ = check.__doc__
    run.check = check
    return run


def registered_components(registry=None) -> list[tuple[str, str, type]]:
    """``(kind, name, cls)`` of every registered component (imports them)."""
    reg = registry or default_registry()
    return [(k.kind, name, reg.load(k.kind, name)) for k in KINDS for name in reg.names(k.kind)]


def check_id(kind: Kind, name: str, check: Check) -> str:
    """The test id of ``check`` on the component ``name``: ``robot-puma560-joint_limits``.

    The kind is singular; the check's name loses ``check_`` and the kind's
    word (``check_robot_joint_limits`` -> ``joint_limits``).
    """
    short = check.__name__.removeprefix("check_")
    word = kind.singular.split("_")[-1] if kind.kind != "control_laws" else "control"
    short = short.removeprefix(f"{word}_") or short
    return f"{kind.singular}-{name}-{short}"


def parametrize_with_checks(components: Iterable[tuple] | None = None, *, resources: Resources = None):
    """A ``pytest.mark.parametrize`` over ``(kind, component, check)``, one test per (component, check).

    Parameters
    ----------
    components : iterable, optional
        ``(kind, component)`` or ``(kind, name, component)`` entries, the
        component a class, a ``(class, params)`` pair or an instance, the
        name its name in test ids (the class name when omitted); every
        registered component, by its registry name, when omitted.
    resources : mapping or callable, optional
        Runtime resources by name for the components that declare
        ``required_resources`` (as :func:`check_component`); a component
        whose resources are not given has its checks skipped with a message
        naming them.

    Test ids name the kind, the component and the check:
    ``robot-puma560-joint_limits``, ``jacobian_estimator-broyden-reset``.
    """
    import pytest

    if components is None:
        components = registered_components()
    params, ids = [], []
    for entry in components:
        kind, name, component = entry if len(entry) == 3 else (entry[0], None, entry[1])
        k = _kind(kind)
        target = Subject(subject(component), resources, name=name)
        for check in component_checks(k, target):
            params.append((k.kind, target, _under_pytest(check)))
            ids.append(check_id(k, target.name, check))
    return pytest.mark.parametrize("kind, component, check", params, ids=ids)
