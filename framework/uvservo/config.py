"""Configuration models.

Every component has a frozen pydantic ``<Class>Config`` that forbids unknown
keys. A pipeline config is a TOML file with one table per component (``name``
plus that component's parameters) and the ``[scenario]`` and ``[run]`` tables.
Validation errors name the offending key path and what was expected.

Rules every config model here follows (and :class:`ComponentConfig` gives
every component's):

- numbers must be finite: ``nan`` and ``inf`` are rejected for every float
  field, so a cap such as ``max_joint_speed_rad_s`` cannot be lifted by ``inf``;
  a field that may be unbounded says so by allowing ``"none"`` (below);
- ``true`` and ``false`` are accepted only where the field is a boolean: a
  number field given ``run.max_iterations = true`` is an error, not ``1``;
- ``"none"`` (any case) is the TOML and ``--set`` spelling of None, accepted
  by every field whose value may be None (``estimator.health_max_relative_error
  = "none"``, ``--set run.max_explorations=none``, ``--set run.tolerance_px=none``
  for the default); a field that cannot be None takes ``"none"`` as a plain
  string, e.g. ``run.path = "none"``;
- ``scenario.rotation_deg`` angles lie in [-180, 180] degrees (rejected
  beyond, not normalised) and ``run.seed`` is >= 0.
"""

from __future__ import annotations

import difflib
import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from uvservo.errors import ConfigError, RegistryError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ComponentConfig",
    "read_toml",
    "ScenarioConfig",
    "RunConfig",
    "ComponentSpec",
    "PipelineConfig",
    "COMPONENT_TABLES",
    "load_config",
    "parse_config",
    "apply_overrides",
    "format_validation_error",
    "validate_params",
    "validate_component_params",
    "check_config_model",
]


#: What every config model here is: frozen, unknown keys forbidden, numbers finite.
_MODEL_CONFIG = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


def _admits_bool(annotation: Any) -> bool:
    """Whether a value of ``annotation`` may be (or contain) a bool."""
    if annotation is bool or annotation is Any:
        return True
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return True  # a nested model validates its own fields
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is Literal:
        return any(isinstance(a, bool) for a in args)
    return any(_admits_bool(a) for a in args if a is not Ellipsis)


def _contains_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_contains_bool(v) for v in value)
    return False


def _admits_none(annotation: Any) -> bool:
    return typing.get_origin(annotation) in (typing.Union, types.UnionType) and type(None) in typing.get_args(
        annotation
    )


def _check_value(cls: type[BaseModel], value: Any, info: ValidationInfo) -> Any:
    """The rules every field follows before its own validation: see the module docstring."""
    field = cls.model_fields.get(info.field_name or "")
    if field is None:
        return value
    annotation = field.annotation
    if isinstance(value, str) and value.strip().lower() == "none" and _admits_none(annotation):
        return None
    if _contains_bool(value) and not _admits_bool(annotation):
        raise ValueError("expected a number, not a boolean (true and false are for on/off settings)")
    return value


class ComponentConfig(BaseModel):
    """Base of every component's configuration: frozen, unknown keys forbidden.

    Numbers must be finite; booleans are accepted only by boolean fields;
    ``"none"`` sets a field that may be None to None.
    """

    model_config = _MODEL_CONFIG

    _check_value = field_validator("*", mode="before")(classmethod(_check_value))


class ScenarioConfig(BaseModel):
    """Where the target is and where the camera must go.

    The desired camera pose is given in the initial camera frame: rotate by
    ``rotation_deg`` (scipy ``'xyz'`` Euler angles, degrees) about the camera
    centre (``pivot = "camera"``) or about the target centroid
    (``pivot = "target"``), then translate by ``translation_m`` (expressed in
    the initial camera frame; +z points toward the target).
    """

    model_config = _MODEL_CONFIG

    _check_value = field_validator("*", mode="before")(classmethod(_check_value))

    rotation_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="rotation of the desired camera from the initial one: scipy 'xyz' Euler angles (extrinsic, about "
        "the initial camera's x, then y, then z axis), degrees, each in [-180, 180] (rejected beyond, not "
        "normalised)",
    )
    translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="translation of the desired camera centre, in the initial camera frame (x right, y down, z along "
        "the optical axis toward the target), metres; applied after the rotation",
    )
    pivot: Literal["camera", "target"] = Field(
        "camera",
        description="centre of the rotation: the initial camera centre, or the centroid of the target points",
    )
    points_m: tuple[tuple[float, float, float], ...] | None = Field(
        default=None,
        description="target points (N, 3) in the initial camera frame, metres; default: built-in 6-point set",
    )

    @field_validator("rotation_deg")
    @classmethod
    def _check_rotation(cls, value):
        bad = [a for a in value if not -180.0 <= a <= 180.0]
        if bad:
            raise ValueError(f"every angle must lie in [-180, 180] degrees; got {bad[0]!r}")
        return value

    @field_validator("points_m")
    @classmethod
    def _check_points(cls, value):
        if value is None:
            return value
        pts = np.asarray(value, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 4:
            raise ValueError(f"expected at least 4 points of shape (N, 3), got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        if np.any(pts[:, 2] <= 0):
            raise ValueError("every point must lie in front of the initial camera (z > 0)")
        return value


class RunConfig(BaseModel):
    """How the servo loop runs and when it stops."""

    model_config = _MODEL_CONFIG

    _check_value = field_validator("*", mode="before")(classmethod(_check_value))

    max_iterations: int = Field(1000, gt=0)
    seed: int = Field(0, ge=0, description="seed of every random draw of the run (noise, outliers, samples)")
    dt_s: float = Field(1.0, gt=0, description="control period, seconds")
    tolerance_px: float | None = Field(
        None,
        gt=0,
        description="converged when every point of the mean of the last settle_steps views is within this of its "
        "goal; default: 0.01 px without image noise, else from the noise measured at teaching",
    )
    settle_steps: int | None = Field(
        None,
        ge=1,
        description="views averaged by the convergence test; default: 1 without image noise, else 10",
    )
    noise_frames: int = Field(
        10,
        ge=0,
        description="frames taken standing still at the start to measure the image noise (0: assume none); the "
        "measured noise sets every setting below left at its default",
    )
    noise_dither_pairs: int = Field(
        10,
        ge=0,
        description="pairs of opposite small joint displacements at the start whose views measure the image errors "
        "that depend on the pose and that still frames do not show (rendering, pixel quantization); 0: none",
    )
    noise_dither_rad: float = Field(
        0.002, gt=0, description="displacement of every joint in each dithered view, rad (a pixel or two of image motion)"
    )
    diverge_factor: float = Field(
        50.0, gt=1, description="diverged when the feature error exceeds this times its initial value"
    )
    exploration_step_rad: float | None = Field(
        None,
        gt=0,
        description="joint displacement of each orthogonal exploratory motion; default: 1e-3 rad (the paper's small "
        "motion) without image noise, else 0.1 rad per px of noise, at most 0.05 rad",
    )
    exploration: Literal["central", "forward"] = Field(
        "central", description="finite differences of the exploratory motions: forward (eq. 8) or central"
    )
    exploration_frames: int | None = Field(
        None,
        ge=1,
        description="frames averaged at every exploratory pose (pixel noise falls as 1/sqrt(frames)); default: 1 "
        "without image noise, else 10",
    )
    teach_frames: int | None = Field(
        None,
        ge=1,
        description="frames averaged (robustly) for each teaching view (initial, desired, auxiliary), standing still; "
        "default: 1 without image noise, else enough to bring the noise of the average to 0.035 px (at most 1000)",
    )
    teach_baseline_rad: float = Field(
        0.05,
        ge=0,
        description="joint displacement of the auxiliary teaching views about the desired configuration (0: none)",
    )
    max_explorations: int | None = Field(
        None,
        ge=1,
        description="exploration episodes a run may spend in the loop, the first one included; later requests "
        "of the estimator are declined (and counted); none: no cap",
    )
    explore_on_stall_steps: int | None = Field(
        40,
        ge=1,
        description="re-measure the Jacobian by exploratory motions when the feature error has not fallen 5 % "
        "below its best for this many steps (a stall: the estimate no longer points the way); 'none': never",
    )
    explore_on_error_growth: bool = Field(
        False, description="re-measure the Jacobian by exploratory motions whenever the feature error grows"
    )
    goal_jacobian_px: float | None = Field(
        10.0,
        gt=0,
        description="with image noise that changes between frames, within this image error of the final goal the "
        "law's Jacobian is blended linearly towards J_desired (measured at the goal at teaching, from averaged "
        "frames), entirely at the tolerance: near the goal the steps are small and the online estimate's samples "
        "mostly noise; 'none': never",
    )
    whiten_features: bool = Field(
        True,
        description="with image noise, the loop works in feature coordinates whitened by the feature noise "
        "covariance measured at teaching: the Moore-Penrose law on them is the minimum-variance law",
    )
    path: Literal["none", "image-spiral"] = Field(
        "none",
        description=(
            "'none': servo straight to s_desired (the paper's law); 'image-spiral': servo through "
            "intermediate goals, the features of virtual views in which every point spirals from its "
            "initial to its desired position about the fixed point of the views' 2D similarity"
        ),
    )
    path_step_px: float = Field(10.0, gt=0, description="largest image motion of any point between intermediate goals")
    path_gate_px: float = Field(
        20.0, gt=0, description="the next intermediate goal is set once every point is this close to the current one"
    )
    record_jacobian: bool = Field(False, description="keep the Jacobian used at every step in the record (J)")
    record_reference_jacobian: bool = Field(
        False, description="measure the reference Jacobian (eq. 7-8) each step and record nu (eq. 9)"
    )
    progress: bool = Field(True, description="show progress on a terminal")


class ComponentSpec(BaseModel):
    """One component table: ``name`` plus the component's own parameters."""

    model_config = ConfigDict(frozen=True, extra="allow")

    name: str

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


def __getattr__(name: str) -> Any:
    # COMPONENT_TABLES (config table -> registry kind) is derived from
    # uvservo.kinds, which imports the interfaces, which import this module:
    # so it is built on first use rather than at import.
    if name == "COMPONENT_TABLES":
        from uvservo.kinds import KINDS

        tables = {k.table: k.kind for k in KINDS}
        globals()["COMPONENT_TABLES"] = tables
        return tables
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class PipelineConfig(BaseModel):
    """A whole pipeline: one table per component plus scenario and run."""

    model_config = _MODEL_CONFIG

    robot: ComponentSpec
    camera: ComponentSpec
    extractor: ComponentSpec
    feature: ComponentSpec
    estimator: ComponentSpec
    control: ComponentSpec
    scenario: ScenarioConfig = ScenarioConfig()
    run: RunConfig = RunConfig()


def _loc(loc) -> str:
    return ".".join(str(p) for p in loc)


def format_validation_error(err: ValidationError, prefix: str = "", fields=None) -> str:
    """One line per problem: ``key.path: what was expected (got ...)``."""
    lines = []
    for e in err.errors():
        path = ".".join(p for p in (prefix, _loc(e["loc"])) if p)
        if e["type"] == "extra_forbidden":
            key = str(e["loc"][-1]) if e["loc"] else ""
            msg = f"unknown key '{key}'"
            if fields:
                close = difflib.get_close_matches(key, list(fields), n=1)
                if close:
                    msg += f"; did you mean '{close[0]}'?"
                msg += f" Expected one of: {', '.join(sorted(fields))}"
        elif e["type"] == "missing":
            msg = "required key is missing"
        else:
            msg = f"{e['msg']} (got {e.get('input')!r})"
        lines.append(f"{path}: {msg}")
    return "\n".join(lines)


def validate_params(config_cls: type[BaseModel], params: dict[str, Any], where: str) -> BaseModel:
    """Build ``config_cls(**params)``; raise ConfigError naming ``where.key`` on failure."""
    try:
        return config_cls(**params)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, where, config_cls.model_fields)) from None


def validate_component_params(cls: type, params: dict[str, Any], where: str) -> BaseModel:
    """The config of component class ``cls`` built from ``params``.

    A component whose ``Config`` is the bare :class:`ComponentConfig` (it
    defines none of its own) takes no parameters. Otherwise as
    :func:`validate_params`.

    Parameters
    ----------
    cls : type
        A component class.
    params : dict
        Its parameters, by name.
    where : str
        What to name in errors: ``"jacobian estimator 'broyden'"``, or a
        config table such as ``"estimator"`` (keys are reported as
        ``where.key``).

    Raises
    ------
    ConfigError
        A parameter is unknown or invalid.
    """
    config_cls = cls.Config
    if config_cls is ComponentConfig and params:
        raise ConfigError(
            f"{where} takes no parameters (it defines no Config); got: {', '.join(map(str, params))}"
        )
    return validate_params(config_cls, params, where)


def check_config_model(cfg: Any, where: str) -> None:
    """Raise unless ``cfg`` is a frozen pydantic model forbidding unknown keys.

    Any such model is a valid component ``Config``; subclassing
    :class:`ComponentConfig` is the short way to get one.

    Parameters
    ----------
    cfg : Any
        The candidate config class.
    where : str
        What owns it, named first in the message: ``"The camera 'pinhole'
        (mod:PinholeCamera) from distribution 'uvservo'"``.

    Raises
    ------
    RegistryError
        The message names ``where``, the class and every problem found.
    """
    if not (isinstance(cfg, type) and issubclass(cfg, BaseModel)):
        raise RegistryError(
            f"{where}: its Config is {cfg!r}, which is not a pydantic BaseModel subclass. "
            f"Subclass uvservo.config.ComponentConfig."
        )
    mc = cfg.model_config
    problems = []
    if not mc.get("frozen"):
        problems.append("is not frozen")
    extra = mc.get("extra")
    if extra != "forbid":
        # pydantic's default, None, ignores unknown keys
        problems.append(f"has extra={extra or 'ignore'!r}, expected extra='forbid'")
    if problems:
        raise RegistryError(
            f"{where}: its Config {cfg.__module__}.{cfg.__qualname__} {' and '.join(problems)}. "
            f"Set model_config = ConfigDict(frozen=True, extra='forbid'), or subclass "
            f"uvservo.config.ComponentConfig without changing its model_config."
        )


def parse_config(data: dict[str, Any], source: str = "config") -> PipelineConfig:
    """Validate a config mapping. Component parameters are checked when built."""
    try:
        return PipelineConfig.model_validate(data)
    except ValidationError as err:
        lines = []
        for e in err.errors():
            loc = e["loc"]
            # suggest among the keys of the table the bad key sits in
            table = {"scenario": ScenarioConfig, "run": RunConfig}.get(str(loc[0])) if len(loc) == 2 else None
            fields = (table or PipelineConfig).model_fields
            one = ValidationError.from_exception_data(err.title, [_line_error(e)])
            lines.append(format_validation_error(one, "", fields))
        raise ConfigError(f"Invalid {source}:\n" + "\n".join(lines)) from None


def _line_error(e: dict[str, Any]) -> dict[str, Any]:
    out = {"type": e["type"], "loc": e["loc"], "input": e.get("input")}
    if "ctx" in e:
        out["ctx"] = e["ctx"]
    return out


def read_toml(path: str | Path, what: str = "Config file") -> dict[str, Any]:
    """The TOML document at ``path`` as a dict.

    Raises
    ------
    ConfigError
        The file is missing, unreadable, not UTF-8 or not TOML; the message
        names ``what`` and the path.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} '{path}' does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} '{path}' is a directory; a TOML file was expected") from None
    except OSError as err:
        raise ConfigError(f"{what} '{path}' cannot be read: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{what} '{path}' is not UTF-8 text (byte {err.start} is {raw[err.start:err.start + 1]!r}); "
            "a TOML file was expected"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{what} '{path}' is not valid TOML: {err}") from None


def load_config(path: str | Path, overrides: list[str] | None = None) -> PipelineConfig:
    """Read a TOML pipeline config, apply ``dotted.key=value`` overrides, validate."""
    path = Path(path)
    data = read_toml(path)
    data = apply_overrides(data, overrides or [])
    return parse_config(data, source=f"config '{path}'")


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``--set`` overrides such as ``control.gain=0.3`` or ``scenario.rotation_deg=[0,0,85]``.

    Values are parsed as TOML values; anything that does not parse is a string.
    """
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects dotted.key=value, got '{item}'")
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        if any(not p for p in parts):
            raise ConfigError(f"--set expects dotted.key=value, got '{item}'")
        node = out
        for p in parts[:-1]:
            child = node.get(p)
            if child is None:
                child = node[p] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"--set {key}: '{p}' is not a table")
            else:
                child = node[p] = dict(child)
            node = child
        node[parts[-1]] = _parse_value(value.strip())
    return out
