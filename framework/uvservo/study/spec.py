"""The sweep file: its models, validated with messages that name the key (part of :mod:`uvservo.study`).

A sweep file (TOML, validated by :class:`SweepSpec`) names a base pipeline
config, a seeded generator of random scenarios, the conditions (pixel noise,
outlier fraction) and the methods (sets of ``--set`` overrides, or whole
pipeline files), and the criteria of success. docs/sweeps.md describes every
key. :mod:`uvservo.study.plan` turns a spec into trials.
"""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator

from uvservo.config import ComponentConfig
from uvservo.errors import ConfigError
from uvservo.math.goals import DEFAULT_TRANSLATION_BOX_M

__all__ = [
    "ScenariosSpec",
    "ConditionsSpec",
    "CriteriaSpec",
    "MethodSpec",
    "ReportSpec",
    "SweepSpec",
    "parse_sweep",
]


# ---------------------------------------------------------------- the sweep file
# The sweep models follow the rules of every config model (frozen, unknown keys
# forbidden, numbers finite, booleans only for on/off fields, "none" for None):
# ComponentConfig gives exactly these.
class _Spec(ComponentConfig):
    pass


def _range(value, lo: float, hi: float, what: str, hi_open: bool = False):
    a, b = value
    if not (lo <= a <= b and (b < hi if hi_open else b <= hi)):
        bound = f"[{lo:g}, {hi:g})" if hi_open else f"[{lo:g}, {hi:g}]"
        raise ValueError(f"expected [low, high] with {lo:g} <= low <= high within {bound} {what}; got {list(value)}")
    return value


class ScenariosSpec(_Spec):
    """The random scenarios: goals drawn by :func:`uvservo.math.goals.sample_goals`, the target in view at each."""

    count: int = Field(gt=0, le=1_000_000, description="number of scenarios, at most a million")
    roll_deg: tuple[float, float] = Field(
        (0.0, 180.0),
        description="[low, high] of |roll|, the rotation about the optical axis, degrees, within [0, 180]; the sign "
        "is drawn either way",
    )
    tilt_deg: tuple[float, float] = Field(
        (0.0, 20.0),
        description="[low, high] of the angle between the goal's and the start's optical axes, degrees, within [0, 90)",
    )
    translation_m: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = Field(
        tuple(tuple(r) for r in DEFAULT_TRANSLATION_BOX_M.tolist()),
        description="[[x_low, x_high], [y_low, y_high], [z_low, z_high]] of the goal translation in the initial "
        "camera frame, metres (+z toward the target)",
    )
    pivot: Literal["camera", "target"] = Field("camera", description="rotate about the camera centre or the target centroid")
    margin_px: float = Field(50.0, ge=0, description="every target point at the goal at least this far inside the image")
    min_depth_m: float = Field(0.35, gt=0, description="every target point at the goal at least this far ahead")
    focal_length_px: float | None = Field(
        None, gt=0, description="focal length of the view test; default: the base config's camera's"
    )
    image_size_px: tuple[int, int] | None = Field(
        None, description="(width, height) of the view test; default: the base config's camera's"
    )
    max_attempts: int | None = Field(None, gt=0, description="candidates drawn before giving up; default 1000 per scenario")

    @field_validator("roll_deg")
    @classmethod
    def _roll(cls, v):
        return _range(v, 0.0, 180.0, "degrees")

    @field_validator("tilt_deg")
    @classmethod
    def _tilt(cls, v):
        return _range(v, 0.0, 90.0, "degrees", hi_open=True)

    @field_validator("translation_m")
    @classmethod
    def _box(cls, v):
        for axis, (a, b) in zip("xyz", v):
            if a > b:
                raise ValueError(f"expected [low, high] per axis with low <= high; the {axis} range is {[a, b]}")
        return v

    @field_validator("image_size_px")
    @classmethod
    def _size(cls, v):
        if v is not None and min(v) <= 0:
            raise ValueError(f"expected a positive (width, height) in pixels; got {list(v)}")
        return v


class ConditionsSpec(_Spec):
    """Image conditions; every combination of the lists is one condition. A list left out is not set."""

    noise_std_px: tuple[float, ...] | None = Field(
        None, description="values of camera.noise_std_px, Gaussian pixel noise, px (>= 0)"
    )
    outlier_fraction: tuple[float, ...] | None = Field(
        None, description="values of camera.outlier_fraction, the share of points replaced by outliers, in [0, 1)"
    )

    @field_validator("noise_std_px")
    @classmethod
    def _noise(cls, v):
        if v is not None:
            if not v:
                raise ValueError("expected at least one value, or leave the key out")
            bad = [x for x in v if x < 0]
            if bad:
                raise ValueError(f"every noise level must be >= 0 px; got {bad[0]!r}")
        return v

    @field_validator("outlier_fraction")
    @classmethod
    def _outliers(cls, v):
        if v is not None:
            if not v:
                raise ValueError("expected at least one value, or leave the key out")
            bad = [x for x in v if not 0.0 <= x < 1.0]
            if bad:
                raise ValueError(f"every outlier fraction must lie in [0, 1); got {bad[0]!r}")
        return v


class CriteriaSpec(_Spec):
    """What a successful trial is: converged, and every bound below met ("none" lifts a bound)."""

    points_in_view: bool = Field(True, description="no target point ever left the image")
    max_retreat_m: float | None = Field(
        0.25,
        gt=0,
        description="retreat below this, metres: how far the camera centre got from the target centroid beyond the "
        "larger of its start and goal distances",
    )
    max_position_error_m: float | None = Field(0.005, gt=0, description="final camera position error at most this, metres")
    max_rotation_error_deg: float | None = Field(0.5, gt=0, description="final camera rotation error at most this, degrees")

    def describe(self) -> str:
        """The criteria in words."""
        parts = ["converged"]
        if self.points_in_view:
            parts.append("every point in view throughout")
        if self.max_retreat_m is not None:
            parts.append(f"retreat < {self.max_retreat_m:g} m")
        if self.max_position_error_m is not None:
            parts.append(f"final position error <= {1e3 * self.max_position_error_m:g} mm")
        if self.max_rotation_error_deg is not None:
            parts.append(f"final rotation error <= {self.max_rotation_error_deg:g} deg")
        return ", ".join(parts)


_METHOD_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class MethodSpec(_Spec):
    """A method: the base config with ``set`` overrides, or a whole pipeline file with them."""

    config: str | None = Field(
        None,
        description="a pipeline config file (relative to the sweep file) whose component tables and [run] replace the "
        "base's; the scenario is the trial's",
    )
    set: tuple[str, ...] = Field((), description="--set overrides, 'table.key=value', applied after config")
    description: str = Field("", description="a line for the summary")

    @field_validator("set")
    @classmethod
    def _items(cls, v):
        bad = [s for s in v if "=" not in s or not s.split("=", 1)[0].strip()]
        if bad:
            raise ValueError(f"expected 'table.key=value' items such as 'estimator.name=broyden'; got {bad[0]!r}")
        return v


class ReportSpec(_Spec):
    """How the summary bins the trials."""

    roll_bins_deg: tuple[float, ...] = Field(
        (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0),
        description="edges of the |roll| bins of the success-rate table and figure, degrees, increasing",
    )
    failed_trials_listed: int = Field(50, ge=0, description="failed trials listed in summary.md")

    @field_validator("roll_bins_deg")
    @classmethod
    def _bins(cls, v):
        if len(v) < 2 or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(f"expected at least two increasing edges, degrees; got {list(v)}")
        return v


class SweepSpec(_Spec):
    """A sweep file."""

    title: str = Field("", description="a title for the summary")
    base: str = Field(description="the base pipeline config, relative to the sweep file; its [scenario] gives the target")
    seed: int = Field(0, ge=0, description="seed of the scenarios and of every trial's run.seed")
    scenarios: ScenariosSpec
    conditions: ConditionsSpec = ConditionsSpec()
    methods: dict[str, MethodSpec] = Field(description="name -> method, in the order of the file")
    criteria: CriteriaSpec = CriteriaSpec()
    report: ReportSpec = ReportSpec()

    @field_validator("methods")
    @classmethod
    def _methods(cls, v):
        if not v:
            raise ValueError("expected at least one method, e.g. [methods.reference] with set = []")
        bad = [name for name in v if not _METHOD_NAME.match(name)]
        if bad:
            raise ValueError(
                f"method names are used in trial IDs and file names: letters, digits and _ . + -, starting with a "
                f"letter or digit; got {bad[0]!r}"
            )
        return v


#: the model at each table of a sweep file, for the suggestions of unknown keys
_TABLES: dict[str, type] = {
    "": SweepSpec,
    "scenarios": ScenariosSpec,
    "conditions": ConditionsSpec,
    "criteria": CriteriaSpec,
    "report": ReportSpec,
}


def _model_at(loc: tuple) -> type | None:
    if len(loc) >= 2 and loc[0] == "methods":  # ("methods", name) is a method's table
        return MethodSpec if len(loc) == 2 else None
    return _TABLES.get(".".join(str(p) for p in loc))


def parse_sweep(data: dict[str, Any], source: str = "sweep file") -> SweepSpec:
    """Validate a sweep mapping.

    Raises
    ------
    ConfigError
        One line per problem, naming the key path (``scenarios.roll_deg``,
        ``methods.pbvs.sett``) and what was expected; a misspelt key gets the
        closest known one.
    """
    import difflib

    try:
        return SweepSpec.model_validate(data)
    except ValidationError as err:
        lines = []
        for e in err.errors():
            loc = tuple(e["loc"])
            path = ".".join(str(p) for p in loc) or "(top level)"
            if e["type"] == "extra_forbidden":
                key = str(loc[-1])
                model = _model_at(loc[:-1])
                fields = sorted(model.model_fields) if model else []
                msg = f"unknown key '{key}'"
                close = difflib.get_close_matches(key, fields, n=1)
                if close:
                    msg += f"; did you mean '{close[0]}'?"
                if fields:
                    msg += f" Expected one of: {', '.join(fields)}"
            elif e["type"] == "missing":
                model = _model_at(loc[:-1])
                what = (model.model_fields[str(loc[-1])].description or "") if model and str(loc[-1]) in model.model_fields else ""
                msg = "required key is missing" + (f" ({what})" if what else "")
            else:
                msg = f"{e['msg']} (got {e.get('input')!r})"
            lines.append(f"{path}: {msg}")
        raise ConfigError(f"Invalid {source}:\n" + "\n".join(lines)) from None
