"""Configuration: the pydantic models of a pipeline file, and reading them from TOML.

Every component has a frozen pydantic ``<Class>Config`` that forbids unknown
keys (subclass :class:`ComponentConfig`). A pipeline config is a TOML file
with one table per component (``name`` plus that component's parameters;
the tables are those of :data:`uvservo.kinds.KINDS`) and the ``[scenario]``
and ``[run]`` tables. Validation errors name the offending key path and what
was expected; a misspelt key gets the closest valid one.

Rules every config model here follows (and :class:`ComponentConfig` gives
every component's):

- numbers must be finite: ``nan`` and ``inf`` are rejected for every float
  field, so a cap such as ``max_joint_speed_rad_s`` cannot be lifted by ``inf``;
  a field that may be unbounded says so by allowing ``"none"`` (below);
- settings that scale commands are bounded: ``run.dt_s`` lies in
  [1e-06, 3600] seconds, the joint displacements the loop makes on its own
  (``exploration_step_rad``, ``noise_dither_rad``, ``teach_baseline_rad``)
  are at most 1 rad;
- ``true`` and ``false`` are accepted only where the field is a boolean: a
  number field given ``run.max_iterations = true`` is an error, not ``1``;
- ``"none"`` (any case) is the TOML and ``--set`` spelling of None, accepted
  by every field whose value may be None (``estimator.health_max_relative_error
  = "none"``, ``--set run.max_explorations=none``, ``--set run.tolerance_px=none``
  for the default); a field that cannot be None takes ``"none"`` as a plain
  string, e.g. ``run.path = "none"``;
- ``scenario.rotation_deg`` angles lie in [-180, 180] degrees (rejected
  beyond, not normalised) and ``run.seed`` is >= 0.

Files are read as :func:`read_toml` says: regular files only, at most
4 MiB, UTF-8 without a byte-order mark (a BOM is named in the error), tables
and arrays nested at most 32 deep; a ``--set`` value holding a line break is
an error.
"""

from uvservo.component import (
    ComponentConfig,
    check_config_model,
    format_validation_error,
    validate_component_params,
    validate_params,
)

from .goals import random_goals
from .models import (
    DT_S_RANGE,
    JOINT_STEP_RAD_RANGE,
    MAX_ITERATIONS,
    ComponentSpec,
    HealthConfig,
    PipelineConfig,
    RunConfig,
    ScenarioConfig,
)
from .reading import MAX_CONFIG_BYTES, MAX_NESTING, apply_overrides, load_config, parse_config, read_toml, tomllib

__all__ = [
    "ComponentConfig",
    "HealthConfig",
    "read_toml",
    "ScenarioConfig",
    "RunConfig",
    "ComponentSpec",
    "PipelineConfig",
    "load_config",
    "parse_config",
    "apply_overrides",
    "format_validation_error",
    "validate_params",
    "validate_component_params",
    "check_config_model",
    "random_goals",
    "tomllib",
    "MAX_CONFIG_BYTES",
    "MAX_NESTING",
    "DT_S_RANGE",
    "JOINT_STEP_RAD_RANGE",
    "MAX_ITERATIONS",
]
