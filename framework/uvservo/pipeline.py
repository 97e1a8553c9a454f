"""A pipeline: six components, the run settings and a scenario, built in Python or from a config file.

:meth:`Pipeline.servo` gives the servo loop over the components, for a real
arm and camera; :meth:`Pipeline.run` runs it in simulation on the scenario
and evaluates it against ground truth.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from uvservo.config import PipelineConfig, RunConfig, ScenarioConfig, validate_component_params
from uvservo.errors import ConfigError
from uvservo.kinds import TABLES
from uvservo.interfaces import Camera, ControlLaw, FeatureExtractor, JacobianEstimator, ProjectiveFeature, Robot
from uvservo.servo import ROLES, Servo, Teaching
from uvservo.servo.loop import check_roles

if TYPE_CHECKING:  # the simulation is imported only when a simulated run is asked for
    from uvservo.sim import RunRecord, Scene

__all__ = ["Pipeline", "Teaching"]


class Pipeline:
    """Six components and how to run them.

    Parameters
    ----------
    robot, camera, extractor, feature, estimator, control : components
        Instances of the six interfaces.
    run : RunConfig, optional
        Loop settings (iterations, tolerance, seed, ...).
    scenario : ScenarioConfig, optional
        The simulated scenario :meth:`run` uses when given none.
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
        scenario: ScenarioConfig | None = None,
        names: dict[str, str] | None = None,
    ):
        parts = dict(robot=robot, camera=camera, extractor=extractor, feature=feature, estimator=estimator, control=control)
        check_roles("Pipeline", **parts)
        self.robot, self.camera, self.extractor = robot, camera, extractor
        self.feature, self.estimator, self.control = feature, estimator, control
        self.run_config = run or RunConfig()
        self.scenario = scenario or ScenarioConfig()
        self.names = names or _registered_names(parts)

    @classmethod
    def from_config(cls, config: PipelineConfig, registry=None) -> "Pipeline":
        """Build every component through the registry, validating its parameters; keep the scenario."""
        from uvservo.registry import default_registry

        reg = registry or default_registry()
        parts = {}
        for table, kind in TABLES.items():
            spec = getattr(config, table)
            component = reg.load(kind.kind, spec.name)
            try:
                component_config = validate_component_params(component, spec.params, table)
            except ConfigError as err:
                raise ConfigError(f"Invalid parameters of {kind.label} '{spec.name}':\n{err}") from None
            parts[table] = component(component_config)
        names = {table: getattr(config, table).name for table in TABLES}
        return cls(**parts, run=config.run, scenario=config.scenario, names=names)

    def resolved_config(self, scenario: ScenarioConfig | None = None) -> dict[str, Any]:
        """Every component's full parameters (defaults included), scenario and run."""
        out: dict[str, Any] = {}
        for role in ROLES:
            obj = getattr(self, role)
            out[role] = {"name": self.names.get(role, type(obj).__name__), **obj.config.model_dump(mode="json")}
        out["scenario"] = (scenario or self.scenario).model_dump(mode="json")
        out["run"] = self.run_config.model_dump(mode="json")
        return out

    def servo(self) -> Servo:
        """The servo loop over the six components: what runs on hardware."""
        return Servo(self.robot, self.camera, self.extractor, self.feature, self.estimator, self.control, self.run_config)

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
