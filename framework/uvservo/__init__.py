"""uvservo: uncalibrated visual servoing with projective features.

Build components by name with :func:`make`, compose them in a
:class:`Pipeline`, and run a scenario::

    import uvservo
    pipe = uvservo.Pipeline.from_config(uvservo.load_config("examples/configs/trifocal_b.toml"))
    record = pipe.run()  # in simulation, on the config's scenario

``pipe.servo()`` is the same loop for a real arm and camera. The simulation
(:mod:`uvservo.sim`: ``Scene``, ``RunRecord``, ``simulate``) is imported only
when first used, so that importing the loop never imports it.
"""

from uvservo.config import (
    ComponentConfig,
    PipelineConfig,
    RunConfig,
    ScenarioConfig,
    load_config,
    parse_config,
)
from uvservo.errors import (
    ConfigError,
    DegenerateGeometryError,
    JointLimitError,
    LostFeaturesError,
    RegistryError,
    ServoFault,
    SingularJacobianError,
    UnknownComponentError,
    UnreachableError,
    UvservoError,
)
from uvservo.interfaces import (
    Camera,
    ControlLaw,
    FeatureExtractor,
    ImagePoints,
    JacobianEstimator,
    Observation,
    ProjectiveFeature,
    Robot,
)
from uvservo.pipeline import Pipeline
from uvservo.record import STATUSES, ServoRecord
from uvservo.registry import KINDS, Registry, list_components, load, make
from uvservo.servo import Servo, Teaching

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "make",
    "load",
    "list_components",
    "Registry",
    "KINDS",
    "Pipeline",
    "Servo",
    "Teaching",
    "ServoRecord",
    "RunRecord",
    "STATUSES",
    "load_config",
    "parse_config",
    "ComponentConfig",
    "PipelineConfig",
    "RunConfig",
    "ScenarioConfig",
    "Robot",
    "Camera",
    "FeatureExtractor",
    "ProjectiveFeature",
    "JacobianEstimator",
    "ControlLaw",
    "Scene",
    "Observation",
    "ImagePoints",
    "simulate",
    "World",
    "UvservoError",
    "ConfigError",
    "RegistryError",
    "UnknownComponentError",
    "ServoFault",
    "DegenerateGeometryError",
    "LostFeaturesError",
    "SingularJacobianError",
    "UnreachableError",
    "JointLimitError",
]


_SIMULATION = {"Scene", "RunRecord", "simulate", "World"}


def __getattr__(name: str):
    if name in _SIMULATION:
        import uvservo.sim

        return getattr(uvservo.sim, name)
    raise AttributeError(f"module 'uvservo' has no attribute {name!r}")
