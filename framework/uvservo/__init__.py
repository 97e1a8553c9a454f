"""uvservo: uncalibrated visual servoing with projective features.

Build components by name with :func:`make`, compose them in a
:class:`Pipeline`, and run a scenario::

    import uvservo
    pipe = uvservo.Pipeline.from_config(uvservo.load_config("examples/configs/translation_b.toml"))
    record = pipe.run(uvservo.ScenarioConfig(translation_m=(0.054, 0.054, -0.054)))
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
    Scene,
)
from uvservo.pipeline import Pipeline
from uvservo.record import STATUSES, RunRecord
from uvservo.registry import KINDS, Registry, list_components, load, make

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "make",
    "load",
    "list_components",
    "Registry",
    "KINDS",
    "Pipeline",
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
