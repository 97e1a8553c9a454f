"""Sweeps over random scenarios, conditions and methods: the logic of ``uvservo sweep``.

A sweep file (TOML, validated by :class:`SweepSpec`) names a base pipeline
config, a seeded generator of random scenarios, the conditions (pixel noise,
outlier fraction) and the methods (sets of ``--set`` overrides, or whole
pipeline files), and the criteria of success. A **trial** is one (scenario,
condition, method); its ID is ``s<scenario>-c<condition>-<method>``
(``s00012-c0-trifocal``), its index its place in the sweep's order
(scenarios outermost, then conditions, then methods).

Determinism: the scenarios are drawn once, by
:func:`uvservo.math.goals.sample_goals` with the sweep's ``seed``; each
trial's ``run.seed`` is :func:`trial_seed` of the sweep's seed, the
scenario's index and the condition's index (the methods of one scenario and
condition see the same noise draw: a paired comparison). Nothing depends on
which process or machine runs a trial, so every runner gives the same rows.

Outputs under ``OUT``: ``trials/<ID>/summary.json`` per trial (and
``record.npz`` with ``records=True``), each written atomically by the process
that collects the results, and holding a hash of the trial's config: a trial
whose summary is there with the same hash is not run again (resume).
``trials.csv`` (one row per finished trial, floats written exactly),
``summary.md``, ``summary.json`` (per-method statistics), ``methods/<name>.toml``
(each method's pipeline config, the scenario aside) and ``figures/``.

Layers: the spec models and :func:`trial_seed`, :func:`judge`,
:func:`method_statistics`, :func:`markdown_summary`, :func:`trials_csv` are
pure; :class:`Sweep` assembles the trials; :func:`run_sweep` runs them
serially, in processes or on Dask, and :func:`rerun_trial` runs one again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import shlex
import signal
import statistics
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Iterable, Literal, Sequence, TextIO

import numpy as np
from pydantic import Field, ValidationError, field_validator

from uvservo.compare import assemble, dump_toml
from uvservo.config import ComponentConfig, apply_overrides, parse_config, read_toml
from uvservo.errors import ConfigError, RegistryError
from uvservo.math.goals import DEFAULT_TRANSLATION_BOX_M
from uvservo.plotting import new_figure

__all__ = [
    "ScenariosSpec",
    "ConditionsSpec",
    "CriteriaSpec",
    "MethodSpec",
    "ReportSpec",
    "SweepSpec",
    "parse_sweep",
    "load_sweep",
    "trial_seed",
    "Trial",
    "Method",
    "Sweep",
    "run_trial",
    "SweepProgress",
    "SweepOutcome",
    "run_sweep",
    "trial_row",
    "judge",
    "method_statistics",
    "markdown_summary",
    "trials_csv",
    "read_trials_csv",
    "success_by_roll_figure",
    "iterations_by_roll_figure",
    "Rerun",
    "rerun_trial",
    "ROW_FIELDS",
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


def load_sweep(path: str | Path) -> "Sweep":
    """Read, validate and assemble the sweep file at ``path`` (see :class:`Sweep`)."""
    path = Path(path)
    spec = parse_sweep(read_toml(path, "Sweep file"), source=f"sweep file '{path}'")
    return Sweep(spec, path)


# ---------------------------------------------------------------- trials
def trial_seed(sweep_seed: int, scenario: int, condition: int) -> int:
    """The ``run.seed`` of a trial: from the sweep's seed and the scenario's and condition's indices, in [0, 2**32).

    Independent of the method (methods are compared on the same draws) and of
    whatever runs the trial.
    """
    return int(np.random.SeedSequence([sweep_seed, scenario, condition]).generate_state(1, np.uint32)[0])


def _exact(x: float) -> str:
    return repr(float(x))


@dataclass(frozen=True)
class Trial:
    """One (scenario, condition, method) of a sweep.

    Attributes
    ----------
    id : ``s<scenario, 5 digits>-c<condition>-<method>``
    index : place in the sweep's order
    scenario, condition : indices
    method : method name
    seed : the trial's ``run.seed``
    rotation_deg : (3,) scipy ``'xyz'`` Euler angles of the goal, degrees
    translation_m : (3,) goal translation in the initial camera frame, metres
    pivot : ``"camera"`` or ``"target"``
    roll_deg, tilt_deg, tilt_axis_deg : how the goal was drawn, degrees
    noise_std_px, outlier_fraction : the condition (None: not set by the sweep)
    """

    id: str
    index: int
    scenario: int
    condition: int
    method: str
    seed: int
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    pivot: str
    roll_deg: float
    tilt_deg: float
    tilt_axis_deg: float
    noise_std_px: float | None = None
    outlier_fraction: float | None = None

    def overrides(self) -> list[str]:
        """The trial's ``--set`` items over its method's config: scenario, seed, condition (floats exact)."""
        out = [
            "scenario.rotation_deg=[" + ",".join(_exact(v) for v in self.rotation_deg) + "]",
            "scenario.translation_m=[" + ",".join(_exact(v) for v in self.translation_m) + "]",
            f"scenario.pivot={self.pivot}",
            f"run.seed={self.seed}",
        ]
        if self.noise_std_px is not None:
            out.append(f"camera.noise_std_px={_exact(self.noise_std_px)}")
        if self.outlier_fraction is not None:
            out.append(f"camera.outlier_fraction={_exact(self.outlier_fraction)}")
        return out


@dataclass(frozen=True)
class Method:
    """A method, assembled: its config mapping without the trial's keys.

    Attributes
    ----------
    name : its name in the sweep file
    data : the pipeline config mapping (the base's scenario, ``run.progress = false``)
    config_path : the file its components come from (the method's ``config``, else the base)
    set : its ``--set`` overrides
    dropped : parameters dropped because a renamed component does not take them
    description : its line in the sweep file
    """

    name: str
    data: dict[str, Any]
    config_path: Path
    set: tuple[str, ...]
    dropped: tuple[str, ...]
    description: str = ""

    @cached_property
    def hash(self) -> str:
        """A hash of :attr:`data`."""
        return hashlib.sha256(json.dumps(self.data, sort_keys=True, default=str).encode()).hexdigest()


def _camera_view(data: dict[str, Any]) -> tuple[float | None, tuple[int, int] | None]:
    """Focal length and image size of the config's camera, defaults filled in (None where it has none)."""
    from uvservo.registry import default_registry

    cam = dict(data.get("camera") or {})
    name = cam.pop("name", None)
    if not isinstance(name, str):
        return None, None
    try:
        config = default_registry().load("cameras", name).Config(**cam)
    except Exception:  # reported properly when the method is built
        return None, None
    f = getattr(config, "focal_length_px", None)
    w, h = getattr(config, "image_width_px", None), getattr(config, "image_height_px", None)
    return f, ((int(w), int(h)) if w and h else None)


class Sweep:
    """A validated sweep file, its methods assembled and its scenarios drawn.

    Parameters
    ----------
    spec : the validated file
    path : where it was read from; relative paths in it are relative to its directory

    Raises
    ------
    ConfigError
        A missing or invalid base or method config, or scenarios that cannot
        be drawn in view.
    """

    def __init__(self, spec: SweepSpec, path: str | Path):
        from uvservo.math.goals import sample_goals

        self.spec, self.path = spec, Path(path)
        root = self.path.parent
        self.base_path = Path(os.path.normpath(root / spec.base))
        self.base = read_toml(self.base_path, "Base config (base)")
        self.methods: dict[str, Method] = {}
        for name, m in spec.methods.items():
            cfg = Path(os.path.normpath(root / m.config)) if m.config else self.base_path
            pipe = read_toml(cfg, f"Config of method '{name}'") if m.config else None
            try:
                data, dropped = assemble(self.base, m.set, pipe)
            except (ConfigError, RegistryError) as err:
                raise type(err)(f"sweep '{self.path}', method '{name}': {err}") from None
            data = apply_overrides(data, ["run.progress=false"])
            self.methods[name] = Method(name, data, cfg, tuple(m.set), tuple(dropped), m.description)
        sc = spec.scenarios
        f, size = _camera_view(self.base)
        self.focal_length_px = sc.focal_length_px or f or 800.0
        self.image_size_px = tuple(sc.image_size_px or size or (1000, 1000))
        points = (self.base.get("scenario") or {}).get("points_m")
        try:
            self.goals = sample_goals(
                sc.count,
                spec.seed,
                max_roll_deg=sc.roll_deg[1],
                min_roll_deg=sc.roll_deg[0],
                max_tilt_deg=sc.tilt_deg[1],
                min_tilt_deg=sc.tilt_deg[0],
                translation_box_m=np.asarray(sc.translation_m, dtype=float),
                pivot=sc.pivot,
                points_m=points,
                focal_length_px=self.focal_length_px,
                image_size_px=self.image_size_px,
                margin_px=sc.margin_px,
                min_depth_m=sc.min_depth_m,
                max_attempts=sc.max_attempts,
            )
        except ValueError as err:
            raise ConfigError(f"sweep '{self.path}', [scenarios]: {err}") from None
        cond = spec.conditions
        noise = cond.noise_std_px if cond.noise_std_px is not None else (None,)
        outliers = cond.outlier_fraction if cond.outlier_fraction is not None else (None,)
        self.conditions: list[tuple[float | None, float | None]] = [(n, o) for n in noise for o in outliers]
        self._trials: list[Trial] | None = None

    # ------------------------------------------------------------ trials
    def trials(self) -> list[Trial]:
        """Every trial, in the sweep's order."""
        if self._trials is None:
            g, out = self.goals, []
            names = list(self.methods)
            for s in range(len(g)):
                for c, (noise, outliers) in enumerate(self.conditions):
                    seed = trial_seed(self.spec.seed, s, c)
                    for m, name in enumerate(names):
                        out.append(
                            Trial(
                                id=f"s{s:05d}-c{c}-{name}",
                                index=(s * len(self.conditions) + c) * len(names) + m,
                                scenario=s,
                                condition=c,
                                method=name,
                                seed=seed,
                                rotation_deg=tuple(float(v) for v in g.rotation_deg[s]),
                                translation_m=tuple(float(v) for v in g.translation_m[s]),
                                pivot=g.pivot,
                                roll_deg=float(g.roll_deg[s]),
                                tilt_deg=float(g.tilt_deg[s]),
                                tilt_axis_deg=float(g.tilt_axis_deg[s]),
                                noise_std_px=noise,
                                outlier_fraction=outliers,
                            )
                        )
            self._trials = out
        return self._trials

    def trial(self, trial_id: str) -> Trial:
        """The trial named ``trial_id`` (``s00012-c0-trifocal``); ConfigError naming the valid form if none."""
        for t in self.trials():
            if t.id == trial_id:
                return t
        examples = ", ".join(t.id for t in self.trials()[:3])
        raise ConfigError(
            f"sweep '{self.path}' has no trial '{trial_id}': expected s<scenario>-c<condition>-<method> with scenario "
            f"< {len(self.goals)}, condition < {len(self.conditions)}, method one of {', '.join(self.methods)} "
            f"(e.g. {examples})"
        )

    def trial_data(self, trial: Trial) -> dict[str, Any]:
        """The pipeline config mapping of ``trial``."""
        return apply_overrides(self.methods[trial.method].data, trial.overrides())

    def config_hash(self, trial: Trial) -> str:
        """A hash of everything that decides ``trial``'s result: its method's config and its own keys."""
        text = self.methods[trial.method].hash + "\n" + "\n".join(trial.overrides())
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def condition_label(self, c: int) -> str:
        noise, outliers = self.conditions[c]
        parts = []
        if noise is not None:
            parts.append(f"noise {noise:g} px")
        if outliers is not None:
            parts.append(f"outliers {outliers:g}")
        return ", ".join(parts) or "as configured"

    def validate(self) -> None:
        """Build every method's pipeline under every condition on the first scenario.

        Raises
        ------
        ConfigError, RegistryError
            Naming the method and condition, and the bad key.
        """
        from uvservo.pipeline import Pipeline

        if not len(self.goals):
            return
        by_key = {(t.condition, t.method): t for t in self.trials() if t.scenario == 0}
        for (c, name), t in by_key.items():
            where = f"method '{name}'" + (f" under condition {c} ({self.condition_label(c)})" if len(self.conditions) > 1 or self.conditions[0] != (None, None) else "")
            try:
                Pipeline.from_config(parse_config(self.trial_data(t), source=f"config of {where}"))
            except (ConfigError, RegistryError) as err:
                raise type(err)(f"sweep '{self.path}', {where}:\n{err}") from None

    def command(self, trial: Trial, out: str | Path | None = None) -> str:
        """A ``uvservo run`` command line that runs ``trial`` exactly as the sweep does.

        It names the method's config file with its ``--set`` overrides when
        that gives the trial's config; otherwise (the method dropped keys, or
        its file's scenario differs from the base's) it names
        ``out/methods/<method>.toml``, which :func:`run_sweep` writes.
        """
        method = self.methods[trial.method]
        sets = [*method.set, *trial.overrides()]
        target = self.trial_data(trial)
        try:
            plain = apply_overrides(read_toml(method.config_path), [*sets, "run.progress=false"])
        except ConfigError:
            plain = None
        if plain == target:
            path = method.config_path
        else:
            path = Path(out if out is not None else "OUT") / "methods" / f"{method.name}.toml"
            sets = trial.overrides()
        return shlex.join(["uvservo", "run", str(path), *[a for s in sets for a in ("--set", s)]])


# ---------------------------------------------------------------- running one
def run_trial(data: dict[str, Any], records: bool = False) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """Run the pipeline config mapping ``data`` on its scenario.

    Returns
    -------
    summary : dict
        The record's summary, with ``wall_time_s`` (s, the run alone) and
        ``path_length_m`` (the camera centre's path, metres).
    arrays : dict or None
        The record's arrays (``record.npz``) when ``records``.
    """
    from uvservo.pipeline import Pipeline
    from uvservo.plotting import path_length_m

    config = parse_config(data, source="trial config")
    pipeline = Pipeline.from_config(config)
    t0 = time.perf_counter()
    record = pipeline.run(config.scenario)
    wall = time.perf_counter() - t0
    summary = record.summary()
    summary["wall_time_s"] = wall
    summary["path_length_m"] = path_length_m(np.asarray(record.T_world_cam).reshape(-1, 4, 4))
    return summary, (record.arrays() if records else None)


def _run_chunk(items: list[tuple[str, dict[str, Any], list[str]]], records: bool) -> list[tuple[str, dict, Any]]:
    """Run the trials ``(id, method data, overrides)`` of one chunk; ``(id, summary, arrays)`` each.

    A run ended by Ctrl-C (status ``interrupted``) is not a result: the
    chunk stops there with KeyboardInterrupt, so that it is run again.
    """
    out = []
    for trial_id, method_data, overrides in items:
        summary, arrays = run_trial(apply_overrides(method_data, overrides), records)
        if summary.get("status") == "interrupted":
            raise KeyboardInterrupt
        out.append((trial_id, summary, arrays))
    return out


def _ignore_sigint() -> None:  # pragma: no cover - runs in the worker processes
    # Ctrl-C is the collecting process's to handle: a worker finishes its chunk
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_serial(chunks, records: bool, on_done) -> None:
    for chunk in chunks:
        on_done(_run_chunk(chunk, records))


def _run_processes(chunks, records: bool, on_done, workers: int) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    futures = [pool.submit(_run_chunk, chunk, records) for chunk in chunks]
    taken: set = set()
    try:
        for future in as_completed(futures):
            taken.add(future)
            on_done(future.result())
    except KeyboardInterrupt:
        for f in futures:
            f.cancel()
        pool.shutdown(wait=True)  # the chunks already running finish, and are kept
        for f in futures:
            if f not in taken and f.done() and not f.cancelled() and f.exception() is None:
                on_done(f.result())
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask():
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "--scheduler and --dask need Dask distributed, which is not installed: pip install 'uvservo[dask]'"
        ) from None
    return distributed


def _run_dask(chunks, records: bool, on_done, workers: int, address: str | None, stream: TextIO) -> None:
    import logging

    distributed = _dask()
    cluster = None
    if address is None:
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
        )
        client = distributed.Client(cluster)
        print(f"Dask LocalCluster of {workers} worker process(es)", file=stream, flush=True)
    else:
        try:
            client = distributed.Client(address, timeout=10)
        except (OSError, TimeoutError, ValueError) as err:
            raise ConfigError(f"--scheduler {address}: cannot connect to the Dask scheduler ({err})") from None
        print(f"Dask scheduler {address}", file=stream, flush=True)
    try:
        futures = [client.submit(_run_chunk, chunk, records, pure=False) for chunk in chunks]
        try:
            for future in distributed.as_completed(futures):
                on_done(future.result())
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------- progress
class SweepProgress:
    """A progress bar of the trials on standard error: one self-overwriting line on a terminal, else a line per 10 %.

    Parameters
    ----------
    total : trials of the sweep
    done : trials finished before this run
    stream : where it goes (default standard error)
    """

    def __init__(self, total: int, done: int = 0, stream: TextIO | None = None):
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.decile = 10 * done // max(total, 1)

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if self.tty:
            if now - self.last > 0.2 or self.done == self.total:
                self.last = now
                self.stream.write("\r" + self.line(now))
                self.stream.flush()
        elif 10 * self.done // max(self.total, 1) > self.decile:
            self.decile = 10 * self.done // max(self.total, 1)
            self.stream.write(self.line(now) + "\n")
            self.stream.flush()

    def line(self, now: float | None = None) -> str:
        now = time.perf_counter() if now is None else now
        frac = self.done / max(self.total, 1)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        ran = self.done - self.start_done
        rate = ran / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta_text = f"ETA {eta:.0f} s" if math.isfinite(eta) else "ETA -"
        return f"  [{bar}] {self.done}/{self.total} trials ({100 * frac:.0f} %)  {rate:.1f} trials/s  {eta_text}   "

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------- rows and statistics
#: the columns of ``trials.csv``: the trial (everything needed to re-run it), then its outcome
ROW_FIELDS: tuple[str, ...] = (
    "trial", "index", "method", "scenario", "condition", "noise_std_px", "outlier_fraction", "seed", "pivot",
    "rotation_x_deg", "rotation_y_deg", "rotation_z_deg", "translation_x_m", "translation_y_m", "translation_z_m",
    "roll_deg", "tilt_deg", "tilt_axis_deg",
    "status", "converged", "success", "failure", "iterations", "explorations", "final_position_error_m",
    "final_rotation_error_deg", "max_retreat_m", "points_left_image", "path_length_m", "final_feature_error",
    "final_image_error_px", "wall_time_s", "reason",
)


def judge(row: dict[str, Any], criteria: CriteriaSpec) -> str:
    """Why ``row`` is not a success (``""`` if it is): its status, or the first criterion a converged run missed."""
    if row["status"] != "converged":
        return row["status"]
    if criteria.points_in_view and row["points_left_image"]:
        return "converged, points left the image"
    if criteria.max_retreat_m is not None and not (row["max_retreat_m"] is not None and row["max_retreat_m"] < criteria.max_retreat_m):
        return f"converged, retreat >= {criteria.max_retreat_m:g} m"
    pos = row["final_position_error_m"]
    if criteria.max_position_error_m is not None and not (pos is not None and pos <= criteria.max_position_error_m):
        return f"converged, position error > {1e3 * criteria.max_position_error_m:g} mm"
    rot = row["final_rotation_error_deg"]
    if criteria.max_rotation_error_deg is not None and not (rot is not None and rot <= criteria.max_rotation_error_deg):
        return f"converged, rotation error > {criteria.max_rotation_error_deg:g} deg"
    return ""


def trial_row(trial: Trial, summary: dict[str, Any], criteria: CriteriaSpec) -> dict[str, Any]:
    """The ``trials.csv`` row of ``trial`` from its summary (None where not measured)."""
    row: dict[str, Any] = {
        "trial": trial.id,
        "index": trial.index,
        "method": trial.method,
        "scenario": trial.scenario,
        "condition": trial.condition,
        "noise_std_px": trial.noise_std_px,
        "outlier_fraction": trial.outlier_fraction,
        "seed": trial.seed,
        "pivot": trial.pivot,
        **{f"rotation_{a}_deg": v for a, v in zip("xyz", trial.rotation_deg)},
        **{f"translation_{a}_m": v for a, v in zip("xyz", trial.translation_m)},
        "roll_deg": trial.roll_deg,
        "tilt_deg": trial.tilt_deg,
        "tilt_axis_deg": trial.tilt_axis_deg,
        "status": summary.get("status"),
        "converged": bool(summary.get("converged")),
        "iterations": int(summary.get("iterations", 0)),
        "explorations": int(summary.get("explorations", 0)),
        "final_position_error_m": summary.get("final_position_error_m"),
        "final_rotation_error_deg": summary.get("final_rotation_error_deg"),
        "max_retreat_m": summary.get("max_retreat_m"),
        "points_left_image": bool(summary.get("points_left_image")),
        "path_length_m": summary.get("path_length_m"),
        "final_feature_error": summary.get("final_feature_error"),
        "final_image_error_px": summary.get("final_image_error_px"),
        "wall_time_s": summary.get("wall_time_s"),
        "reason": summary.get("reason", ""),
    }
    row["failure"] = judge(row, criteria)
    row["success"] = row["failure"] == ""
    return {k: row[k] for k in ROW_FIELDS}


def _csv_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def trials_csv(rows: Iterable[dict[str, Any]]) -> str:
    """The rows as CSV, columns :data:`ROW_FIELDS`; floats written exactly (``repr``), empty where not measured."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(ROW_FIELDS)
    for r in rows:
        writer.writerow([_csv_cell(r[k]) for k in ROW_FIELDS])
    return buf.getvalue()


def read_trials_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``trials.csv``, as strings keyed by :data:`ROW_FIELDS`."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def method_statistics(rows: Sequence[dict[str, Any]], methods: Sequence[str], conditions: int) -> list[dict[str, Any]]:
    """Per method and condition: trials, unreachable, success, rate over reachable trials, iterations,
    exploration episodes, retreat and the failures by status (converged runs that miss a criterion by that criterion)."""
    out = []
    for c in range(conditions):
        for name in methods:
            mine = [r for r in rows if r["method"] == name and r["condition"] == c]
            reach = [r for r in mine if r["status"] != "unreachable"]
            ok = [r for r in reach if r["success"]]
            retreat = [r["max_retreat_m"] for r in reach if r["max_retreat_m"] is not None]
            expl = [r["explorations"] for r in reach]
            out.append(
                {
                    "method": name,
                    "condition": c,
                    "trials": len(mine),
                    "unreachable": len(mine) - len(reach),
                    "reachable": len(reach),
                    "success": len(ok),
                    "success_rate": len(ok) / len(reach) if reach else None,
                    "converged": sum(r["converged"] for r in reach),
                    "iterations_median": _median([r["iterations"] for r in ok]),
                    "iterations_max": max((r["iterations"] for r in ok), default=None),
                    "explorations_mean": float(np.mean(expl)) if expl else None,
                    "explorations_max": max(expl, default=None),
                    "retreat_median_m": _median(retreat),
                    "retreat_max_m": max(retreat, default=None),
                    "failures": dict(Counter(r["failure"] for r in reach if not r["success"]).most_common()),
                }
            )
    return out


def _bins(rows: Sequence[dict[str, Any]], edges: Sequence[float]) -> list[tuple[int, int]]:
    """(successes, reachable trials) per |roll| bin; the last bin includes its upper edge."""
    counts = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:])):
        last = i == len(edges) - 2
        inside = [r for r in rows if r["status"] != "unreachable" and lo <= abs(r["roll_deg"]) and (abs(r["roll_deg"]) <= hi if last else abs(r["roll_deg"]) < hi)]
        counts.append((sum(r["success"] for r in inside), len(inside)))
    return counts


def _f(value, spec: str = ".3f", scale: float = 1.0) -> str:
    return "n/a" if value is None else f"{value * scale:{spec}}"


def markdown_summary(sweep: Sweep, rows: Sequence[dict[str, Any]], command: str = "", wall_time_s: float | None = None, workers: str = "") -> str:
    """The summary page: the study, the criteria, per-method statistics, success by |roll| and the failed trials."""
    spec, g = sweep.spec, sweep.goals
    sc = spec.scenarios
    total = len(sweep.trials())
    stats = method_statistics(rows, list(sweep.methods), len(sweep.conditions))
    lines = [f"# Sweep: {spec.title or sweep.path.stem}", ""]
    if command:
        lines += ["```bash", command, "```", ""]
    box = ", ".join(f"{a} [{lo:g}, {hi:g}]" for a, (lo, hi) in zip("xyz", sc.translation_m))
    lines += [
        f"- base config: `{sweep.base_path}`",
        f"- scenarios: {len(g)} (seed {spec.seed}; |roll| about the optical axis in [{sc.roll_deg[0]:g}, {sc.roll_deg[1]:g}] deg, "
        f"tilt in [{sc.tilt_deg[0]:g}, {sc.tilt_deg[1]:g}] deg, translation {box} m, pivot {sc.pivot}; goals with a "
        f"target point within {sc.margin_px:g} px of the border of the {sweep.image_size_px[0]} x {sweep.image_size_px[1]} px "
        f"image (f = {sweep.focal_length_px:g} px) or nearer than {sc.min_depth_m:g} m rejected: {g.attempts} candidates drawn)",
        f"- conditions: " + "; ".join(f"{c}: {sweep.condition_label(c)}" for c in range(len(sweep.conditions))),
        f"- methods: {len(sweep.methods)}; trials: {total}, finished: {len(rows)}"
        + ("" if len(rows) == total else " (partial: run the same command again to finish)"),
    ]
    if wall_time_s is not None:
        lines.append(f"- wall time of this run: {wall_time_s:.1f} s{f' ({workers})' if workers else ''}")
    lines += [
        "",
        f"**Success**: {spec.criteria.describe()}. Rates are over the reachable trials (the robot's inverse kinematics "
        "found a goal configuration); unreachable ones are counted apart.",
        "",
        "## Per method",
        "",
        "| method | condition | trials | unreachable | success | success rate | iterations, median / max (successes) "
        "| exploration episodes, mean / max | retreat, median / max (m) | failures |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in stats:
        fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"
        rate = _f(s["success_rate"], ".1f", 100.0) + (" %" if s["success_rate"] is not None else "")
        lines.append(
            f"| {s['method']} | {sweep.condition_label(s['condition'])} | {s['trials']} | {s['unreachable']} | {s['success']} "
            f"| **{rate}** | {_f(s['iterations_median'], 'g')} / {_f(s['iterations_max'], 'g')} "
            f"| {_f(s['explorations_mean'], '.2f')} / {_f(s['explorations_max'], 'g')} "
            f"| {_f(s['retreat_median_m'])} / {_f(s['retreat_max_m'])} | {fails} |"
        )
    edges = spec.report.roll_bins_deg
    heads = [f"{lo:g}-{hi:g}" for lo, hi in zip(edges, edges[1:])]
    lines += [
        "",
        "## Success by |roll| (deg): successes / reachable trials",
        "",
        "| method | condition | " + " | ".join(heads) + " |",
        "|---|---|" + "---:|" * len(heads),
    ]
    for c in range(len(sweep.conditions)):
        for name in sweep.methods:
            mine = [r for r in rows if r["method"] == name and r["condition"] == c]
            cells = [f"{k}/{n}" if n else "-" for k, n in _bins(mine, edges)]
            lines.append(f"| {name} | {sweep.condition_label(c)} | " + " | ".join(cells) + " |")
    lines += ["", "## Methods", ""]
    for m in sweep.methods.values():
        text = f"- **{m.name}**: `{m.config_path}`" + (" with " + ", ".join(f"`{s}`" for s in m.set) if m.set else "")
        if m.description:
            text += f": {m.description}"
        if m.dropped:
            text += f" (dropped, not taken by the renamed component: {', '.join(m.dropped)})"
        lines.append(text)
    failed = [r for r in rows if not r["success"]]
    limit = spec.report.failed_trials_listed
    if failed and limit:
        lines += [
            "",
            f"## Failed trials ({len(failed)}{f', the first {limit}' if len(failed) > limit else ''}; "
            "`uvservo sweep SWEEP --trial ID` runs one again)",
            "",
            "| trial | \\|roll\\| (deg) | tilt (deg) | failure | iterations | reason |",
            "|---|---:|---:|---|---:|---|",
        ]
        for r in failed[:limit]:
            reason = str(r["reason"]).replace("|", "\\|")
            lines.append(f"| {r['trial']} | {abs(r['roll_deg']):.1f} | {r['tilt_deg']:.1f} | {r['failure']} | {r['iterations']} | {reason} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- figures
def success_by_roll_figure(sweep: Sweep, rows: Sequence[dict[str, Any]]):
    """Success rate (%) against |roll| (binned), one line per method, one panel per condition."""
    edges = np.asarray(sweep.spec.report.roll_bins_deg)
    centres = (edges[:-1] + edges[1:]) / 2
    n = len(sweep.conditions)
    fig = new_figure(6.5 * n + 0.5, 5.0, wspace=0.2, bottom=0.23, top=0.78)
    for c in range(n):
        ax = fig.add_subplot(1, n, c + 1)
        for i, name in enumerate(sweep.methods):
            mine = [r for r in rows if r["method"] == name and r["condition"] == c]
            counts = _bins(mine, edges)
            rate = np.array([100.0 * k / m if m else np.nan for k, m in counts])
            total = sum(m for _, m in counts)
            ax.plot(centres, rate, marker="o", color=f"C{i % 10}", lw=1.5, label=f"{name} ({total} reachable trials)")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_ylim(-3, 103)
        ax.set_xticks(edges)
        ax.set_xlabel("|roll| about the optical axis, bin centre (deg)")
        ax.set_ylabel("success rate (%)")
        ax.set_title(f"condition {c}: {sweep.condition_label(c)}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    import textwrap

    criteria = textwrap.fill(f"success = {sweep.spec.criteria.describe()}", width=int(14 * (6.5 * n + 0.5)))
    fig.suptitle(f"{sweep.spec.title or sweep.path.stem}: success rate against the roll of the goal\n{criteria}", fontsize=10)
    return fig


def iterations_by_roll_figure(sweep: Sweep, rows: Sequence[dict[str, Any]]):
    """Iterations of every successful trial against its |roll|, one colour per method, one panel per condition."""
    n = len(sweep.conditions)
    fig = new_figure(6.5 * n + 0.5, 4.8, wspace=0.2, bottom=0.24, top=0.84)
    for c in range(n):
        ax = fig.add_subplot(1, n, c + 1)
        for i, name in enumerate(sweep.methods):
            ok = [r for r in rows if r["method"] == name and r["condition"] == c and r["success"]]
            ax.scatter([abs(r["roll_deg"]) for r in ok], [r["iterations"] for r in ok], s=10, color=f"C{i % 10}",
                       alpha=0.7, label=f"{name} ({len(ok)} successes)")
        ax.set_xlim(sweep.spec.report.roll_bins_deg[0], sweep.spec.report.roll_bins_deg[-1])
        ax.set_xlabel("|roll| about the optical axis (deg)")
        ax.set_ylabel("iterations (control commands)")
        ax.set_title(f"condition {c}: {sweep.condition_label(c)}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    fig.suptitle(f"{sweep.spec.title or sweep.path.stem}: iterations of the successful trials against the roll", fontsize=10)
    return fig


# ---------------------------------------------------------------- the sweep
@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: the rows of every finished trial (sweep order) and how many ran now."""

    rows: list[dict[str, Any]]
    total: int
    ran: int
    done_before: int
    interrupted: bool = False
    wall_time_s: float = 0.0
    statistics: list[dict[str, Any]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return len(self.rows) == self.total


def _stored(path: Path, expected_hash: str) -> dict[str, Any] | None:
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if (summary.get("sweep") or {}).get("config_hash") != expected_hash:
        return None
    return summary


def _write_methods(sweep: Sweep, out: Path, methods: Iterable[str]) -> None:
    """``out/methods/<name>.toml``: each method's whole pipeline config, which :meth:`Sweep.command` may name."""
    from uvservo.record import write_atomic

    d = out / "methods"
    d.mkdir(parents=True, exist_ok=True)
    for name in methods:
        m = sweep.methods[name]
        text = dump_toml(m.data, f"method '{m.name}' of sweep {sweep.path.name}: the pipeline of every trial but the scenario and seed")
        write_atomic(d / f"{m.name}.toml", lambda f, t=text: f.write(t.encode()))


def _chunks(items: list, size: int, workers: int = 1) -> list[list]:
    """``items`` in chunks of ``size``, smaller toward the end: no chunk holds more than an eighth of what is left
    per worker, so that the workers finish together (the last chunks hold one trial each)."""
    out, i = [], 0
    while i < len(items):
        n = max(1, min(size, (len(items) - i) // (8 * workers)))
        out.append(items[i : i + n])
        i += n
    return out


def _store_result(
    trial: Trial, summary: dict[str, Any], arrays: dict[str, np.ndarray] | None, config_hash: str, trial_dir: Path,
    criteria: CriteriaSpec,
) -> dict[str, Any]:
    """Write one trial's ``summary.json`` (and ``record.npz``) into ``trial_dir/<ID>``, each atomically; its row.

    The row is built from the file's text, so a resumed sweep gives the very same row.
    """
    from uvservo.record import _json_default, write_atomic

    summary["sweep"] = {
        "trial": trial.id,
        "index": trial.index,
        "method": trial.method,
        "scenario": trial.scenario,
        "condition": trial.condition,
        "seed": trial.seed,
        "overrides": trial.overrides(),
        "config_hash": config_hash,
    }
    d = trial_dir / trial.id
    d.mkdir(parents=True, exist_ok=True)
    if arrays is not None:
        write_atomic(d / "record.npz", lambda f: np.savez_compressed(f, **arrays))
    text = json.dumps(summary, indent=1, default=_json_default) + "\n"
    write_atomic(d / "summary.json", lambda f: f.write(text.encode()))
    return trial_row(trial, json.loads(text), criteria)


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    dask_local: bool = False,
    records: bool = False,
    limit: int | None = None,
    figures: bool = True,
    stream: TextIO | None = None,
    command: str = "",
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> SweepOutcome:
    """Run every trial of ``sweep`` not finished in ``out`` before; write the per-trial files, the CSV, summary and figures.

    Parameters
    ----------
    sweep : the sweep
    out : its results directory
    workers : processes (``ProcessPoolExecutor``), or the workers of a Dask ``LocalCluster`` with ``dask_local``
    scheduler : address of a Dask scheduler (``tcp://host:8786``) to run on
    dask_local : run on a ``distributed.LocalCluster`` of ``workers`` processes
    records : also write each trial's ``record.npz``
    limit : run at most this many of the pending trials (the sweep stays partial)
    figures : write the figures (needs matplotlib)
    stream : where progress goes (default standard error)
    command : the command line, quoted in ``summary.md``
    on_result : called with each new row as it is written

    Ctrl-C stops the sweep: what finished is written (and, with processes,
    the trials running at the time finish and are kept); the outcome says
    ``interrupted``. Running again resumes.
    """
    from uvservo.record import _json_default, write_atomic

    if workers < 1:
        raise ConfigError(f"--workers takes a number of processes >= 1; got {workers}")
    if scheduler is not None and dask_local:
        raise ConfigError("give either --scheduler ADDRESS or --dask local, not both")
    if limit is not None and limit < 0:
        raise ConfigError(f"--limit takes a number of trials >= 0; got {limit}")
    if scheduler is not None or dask_local:
        _dask()  # a missing install fails before anything runs
    stream = stream or sys.stderr
    out = Path(out)
    sweep.validate()
    trials = sweep.trials()
    trial_dir = out / "trials"
    trial_dir.mkdir(parents=True, exist_ok=True)
    _write_methods(sweep, out, sweep.methods)

    criteria = sweep.spec.criteria
    by_id = {t.id: t for t in trials}
    rows: dict[str, dict[str, Any]] = {}
    pending: list[Trial] = []
    hashes = {t.id: sweep.config_hash(t) for t in trials}
    for t in trials:
        stored = _stored(trial_dir / t.id / "summary.json", hashes[t.id])
        if stored is not None:
            rows[t.id] = trial_row(t, stored, criteria)
        else:
            pending.append(t)
    done_before = len(rows)
    if limit is not None:
        pending = pending[:limit]
    where = (
        f"Dask scheduler {scheduler}" if scheduler else f"Dask LocalCluster, {workers} worker(s)" if dask_local
        else f"{workers} process(es)" if workers > 1 else "this process"
    )
    print(
        f"sweep {sweep.path}: {len(trials)} trials ({len(sweep.goals)} scenarios x {len(sweep.conditions)} condition(s) x "
        f"{len(sweep.methods)} method(s)); {done_before} finished before, running {len(pending)} in {where}",
        file=stream,
        flush=True,
    )
    progress = SweepProgress(len(trials), done_before, stream)

    def on_done(results: list[tuple[str, dict, Any]]) -> None:
        for trial_id, summary, arrays in results:
            t = by_id[trial_id]
            rows[t.id] = row = _store_result(t, summary, arrays, hashes[t.id], trial_dir, criteria)
            progress.advance()
            if on_result is not None:
                on_result(row)

    items = [(t.id, sweep.methods[t.method].data, t.overrides()) for t in pending]
    parallel = scheduler is not None or dask_local or workers > 1
    size = max(1, min(8, len(items) // (4 * workers))) if parallel else 1
    chunks = _chunks(items, size, workers) if parallel else _chunks(items, 1)
    interrupted = False
    t0 = time.perf_counter()
    try:
        if not chunks:
            pass
        elif scheduler is not None or dask_local:
            _run_dask(chunks, records, on_done, workers, scheduler, stream)
        elif workers > 1:
            _run_processes(chunks, records, on_done, workers)
        else:
            _run_serial(chunks, records, on_done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        progress.close()
    wall = time.perf_counter() - t0
    ordered = [rows[t.id] for t in trials if t.id in rows]
    outcome = SweepOutcome(ordered, len(trials), len(rows) - done_before, done_before, interrupted, wall)
    outcome.statistics = method_statistics(ordered, list(sweep.methods), len(sweep.conditions))
    if interrupted:
        print(
            f"interrupted: {len(ordered)} of {len(trials)} trials are finished and kept; run the same command to resume",
            file=stream,
            flush=True,
        )
    csv_text = trials_csv(ordered)
    write_atomic(out / "trials.csv", lambda f: f.write(csv_text.encode()))
    md = markdown_summary(sweep, ordered, command, wall, where)
    write_atomic(out / "summary.md", lambda f: f.write(md.encode()))
    stats = {"sweep": str(sweep.path), "trials": len(trials), "finished": len(ordered),
             "criteria": sweep.spec.criteria.describe(), "methods": outcome.statistics}
    js = json.dumps(stats, indent=1, default=_json_default) + "\n"
    write_atomic(out / "summary.json", lambda f: f.write(js.encode()))
    if figures and ordered:
        from uvservo.plotting import save_figure

        paths = save_figure(success_by_roll_figure(sweep, ordered), out / "figures", "success_by_roll")
        paths += save_figure(iterations_by_roll_figure(sweep, ordered), out / "figures", "iterations_by_roll")
    print(
        f"wrote {out / 'trials.csv'}, {out / 'summary.md'}" + (f" and {out / 'figures'}" if figures and ordered else "")
        + f" ({wall:.1f} s for {outcome.ran} trial(s))",
        file=stream,
        flush=True,
    )
    return outcome


# ---------------------------------------------------------------- one trial again
@dataclass
class Rerun:
    """One trial run again: its row now, its stored row (None if not run before), the fields that differ, the command."""

    trial: Trial
    row: dict[str, Any]
    stored: dict[str, Any] | None
    differences: list[str]
    command: str
    directory: Path

    @property
    def reproduces(self) -> bool:
        return self.stored is not None and not self.differences


def rerun_trial(sweep: Sweep, trial_id: str, out: str | Path) -> Rerun:
    """Run trial ``trial_id`` again alone; write its record into ``out/reruns/<ID>/`` and compare with ``out/trials/<ID>``.

    Every field of the row but ``wall_time_s`` is compared.
    """
    from uvservo.record import _json_default, write_atomic

    out = Path(out)
    trial = sweep.trial(trial_id)
    sweep.validate()
    _write_methods(sweep, out, [trial.method])
    summary, arrays = run_trial(sweep.trial_data(trial), records=True)
    d = out / "reruns" / trial.id
    d.mkdir(parents=True, exist_ok=True)
    text = json.dumps(summary, indent=1, default=_json_default) + "\n"
    write_atomic(d / "record.npz", lambda f: np.savez_compressed(f, **arrays))
    write_atomic(d / "summary.json", lambda f: f.write(text.encode()))
    row = trial_row(trial, json.loads(text), sweep.spec.criteria)
    stored_summary = _stored(out / "trials" / trial.id / "summary.json", sweep.config_hash(trial))
    stored = trial_row(trial, stored_summary, sweep.spec.criteria) if stored_summary is not None else None
    diffs = []
    if stored is not None:
        diffs = [f"{k}: stored {stored[k]!r}, now {row[k]!r}" for k in ROW_FIELDS if k != "wall_time_s" and stored[k] != row[k]]
    return Rerun(trial, row, stored, diffs, sweep.command(trial, out), d)
