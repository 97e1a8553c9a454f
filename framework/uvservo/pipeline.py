"""A pipeline: six components, the run settings and a scenario, built in Python or from a config file.

:meth:`Pipeline.servo` gives the servo loop over the components, for a real
arm and camera; :meth:`Pipeline.run` runs it in simulation on the scenario
and evaluates it against ground truth. Records of both carry the resolved
config. A pipeline is a context manager: leaving the ``with`` block, however
it is left, closes every component (:meth:`close`), which releases the
devices that runtime resources gave them::

    with Pipeline.from_config(config, resources={"robot": {"driver": arm}}) as pipeline:
        servo = pipeline.servo()
        ...
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any, Mapping

from uvservo.component import check_resources
from uvservo.config import PipelineConfig, ScenarioConfig, validate_component_params
from uvservo.errors import ConfigError
from uvservo.kinds import TABLES
from uvservo.servo import Servo, Teaching
from uvservo.servo.assembly import Assembly

if TYPE_CHECKING:  # the simulation is imported only when a simulated run is asked for
    from uvservo.sim import RunRecord, Scene

__all__ = ["Pipeline", "Teaching", "close_components"]

log = logging.getLogger("uvservo.pipeline")


class Pipeline(Assembly):
    """Six components and how to run them.

    Parameters
    ----------
    robot, camera, extractor, feature, estimator, control : components
        Instances of the six interfaces (:class:`~uvservo.servo.assembly.Assembly`).
    run : RunConfig, optional
        Loop settings (iterations, tolerance, seed, ...).
    names : dict, optional
        Registry names of the components, for the record (default: those they are registered under).
    scenario : ScenarioConfig, optional
        The simulated scenario :meth:`run` uses when given none; keyword only.
    """

    def __init__(self, *components: Any, scenario: ScenarioConfig | None = None, **settings: Any):
        super().__init__(*components, **settings)
        self.scenario = scenario or ScenarioConfig()
        if not self.names:
            self.names = _registered_names(self.components)

    @classmethod
    def from_config(
        cls,
        config: PipelineConfig,
        registry=None,
        resources: Mapping[str, Mapping[str, Any]] | None = None,
    ) -> "Pipeline":
        """Build every component through the registry, validating its parameters; keep the scenario.

        Parameters
        ----------
        config : PipelineConfig
        registry : Registry, optional
            Default: the installed components.
        resources : dict, optional
            Runtime objects that are not config, by role and name
            (``{"robot": {"driver": arm}}``), for components whose class
            declares ``required_resources``.

        Raises
        ------
        ConfigError
            A parameter is invalid, or ``resources`` names no role.
        RegistryError
            A component is unknown, or a resource it needs is missing (the
            message names it) or given to a component that takes none.

        If building one component fails, those already built are closed.
        """
        from uvservo.registry import default_registry

        reg = registry or default_registry()
        resources = dict(resources or {})
        unknown = sorted(set(resources) - set(TABLES))
        if unknown:
            raise ConfigError(
                f"resources are given by role; {', '.join(map(repr, unknown))} is none. Roles: {', '.join(TABLES)}"
            )
        parts: dict[str, Any] = {}
        try:
            for table, kind in TABLES.items():
                spec = getattr(config, table)
                component = reg.load(kind.kind, spec.name)
                try:
                    component_config = validate_component_params(component, spec.params, table)
                except ConfigError as err:
                    raise ConfigError(f"Invalid parameters of {kind.label} '{spec.name}':\n{err}") from None
                given = check_resources(
                    component, resources.get(table), f"{kind.label} '{spec.name}'",
                    f"Pipeline.from_config(config, resources={{{table!r}: {{'<name>': <object>}}}})",
                )
                parts[table] = component(component_config) if given is None else component(component_config, resources=given)
        except BaseException:
            close_components(parts)
            raise
        names = {table: getattr(config, table).name for table in TABLES}
        return cls(**parts, run=config.run, scenario=config.scenario, names=names)

    def resolved_config(self, scenario: ScenarioConfig | None = None) -> dict[str, Any]:
        """Every component's full parameters (defaults included), scenario and run."""
        out: dict[str, Any] = {}
        for role, obj in self.components.items():
            out[role] = {"name": self.names.get(role, type(obj).__name__), **obj.config.model_dump(mode="json")}
        out["scenario"] = (scenario or self.scenario).model_dump(mode="json")
        out["run"] = self.run_config.model_dump(mode="json")
        return out

    def servo(self, confirm=None) -> Servo:
        """The servo loop over the six components: what runs on hardware. Its records carry :meth:`resolved_config`.

        ``confirm(description) -> bool`` is asked before every motion the
        servo starts on its own (see :class:`~uvservo.servo.Servo`).
        """
        return Servo(
            self.robot, self.camera, self.extractor, self.feature, self.estimator, self.control, self.run_config,
            config=self.resolved_config(), names=self.names, confirm=confirm,
        )

    def close(self) -> None:
        """Close every component (each object once, the control law first, the robot last).

        Every component is closed even when one's ``close()`` raises; the
        first error is raised afterwards, the others noted on it. Safe to
        call more than once if the components' ``close()`` are.
        """
        close_components(self.components)

    def __enter__(self) -> "Pipeline":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, scenario: ScenarioConfig | None = None, scene: "Scene | None" = None, observers=()) -> "RunRecord":
        """Servo in simulation from the robot's start to the goal of ``scenario`` (default: the pipeline's).

        Needs a simulated robot and camera (:mod:`uvservo.sim`). Faults stop
        the robot with zero velocity and end the run with the matching
        status; ``observers`` are called at every step. See
        :func:`uvservo.sim.simulate`.
        """
        from uvservo.sim import simulate

        scenario = scenario or self.scenario
        return simulate(self.servo(), scenario, scene, config=self.resolved_config(scenario), observers=observers)


def _registered_names(parts: dict[str, Any]) -> dict[str, str]:
    """Registry names of the components (class names for unregistered ones)."""
    from uvservo.registry import default_registry

    reg = default_registry()
    return {role: reg.name_of(TABLES[role].kind, type(obj)) or type(obj).__name__ for role, obj in parts.items()}


def close_components(parts: Mapping[str, Any]) -> None:
    """``close()`` every component of ``parts`` (role -> component) once, in reverse order, whatever one raises.

    The first exception (``KeyboardInterrupt`` and ``SystemExit`` included)
    is raised after the last component is closed, with a note naming the
    component and the others that failed.
    """
    failed: list[tuple[str, BaseException]] = []
    seen: set[int] = set()
    for role, obj in reversed(list(parts.items())):
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        close = getattr(obj, "close", None)  # a component built on an interface without close()
        if close is None:
            continue
        try:
            close()
        except BaseException as err:  # noqa: BLE001 - the next components must still be closed
            log.error("closing the %s %s failed", role, type(obj).__name__, exc_info=err)
            failed.append((role, err))
    if failed:
        role, first = failed[0]
        first.add_note(f"raised by close() of the {role} {type(parts[role]).__name__}")
        for other_role, other in failed[1:]:
            first.add_note(f"close() of the {other_role} {type(parts[other_role]).__name__} failed too: "
                           f"{type(other).__name__}: {other}")
        raise first
