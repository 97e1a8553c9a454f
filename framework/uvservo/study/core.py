"""One run of one config, and the one row every study makes of it.

:func:`run` takes a resolved config mapping (or a config file and ``--set``
overrides), runs its scenario in simulation and returns a :class:`Row`: the
measured outcome, the full summary and, when asked, the record's arrays.
:func:`run_jobs` runs a list of :class:`Job` in order; it is the one
function the executor sends to worker processes; :func:`run_all` hands
a list of jobs to the executor in batches and gives their rows in order.
``compare``, ``reproduce``, ``sweep`` and the example scripts all go
through these.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from uvservo.config import apply_overrides, parse_config, read_toml

__all__ = ["Row", "Job", "Interrupted", "run", "run_jobs", "run_all", "resolve", "config_hash", "json_dumps", "number", "finite"]


class Interrupted(KeyboardInterrupt):
    """A study stopped by a signal: ``finished`` of ``total`` runs are kept; ``written`` says its table was written too."""

    def __init__(self, finished: int, total: int, written: bool):
        super().__init__(f"{finished} of {total} runs finished")
        self.finished, self.total, self.written = finished, total, written


def json_dumps(value: Any, indent: int | None = 2) -> str:
    """``value`` as strict JSON text (numpy types, tuples; NaN and inf as null): :func:`uvservo.record.json_dumps`."""
    from uvservo.record import json_dumps as dumps

    return dumps(value, indent=indent)


def config_hash(config: dict[str, Any], version: str | None = None) -> str:
    """A hash of a resolved config mapping (as it reads back from JSON) and, when given, the uvservo version."""
    text = json.dumps(json.loads(json_dumps(config, indent=None)), sort_keys=True, separators=(",", ":"))
    if version is not None:
        text += "\nuvservo " + version
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def number(value: Any) -> float:
    """``value`` as a float; NaN for None (not measured)."""
    return float("nan") if value is None else float(value)


@dataclass
class Row:
    """The outcome of one run: the one row type of every study.

    Numbers are those of the run's summary, NaN where not measured (a value
    the summary holds as null). ``tags`` hold what the study knows of the
    run (the variant's label, the experiment, the trial and its goal, ...);
    they read as attributes and items too: ``row.variant``, ``row["trial"]``.

    Attributes
    ----------
    label : str
        What the study calls the run.
    status, reason : str
        How the run ended, and why.
    converged : bool
    iterations : int
        Control commands sent.
    explorations : int
        Exploration episodes.
    final_position_error_m, final_rotation_error_deg : float
        The final camera pose against the goal, metres and degrees.
    max_retreat_m : float
        How far the camera centre got from the target centroid beyond the
        larger of its start and goal distances, metres.
    points_left_image : bool
    path_length_m : float
        Length of the camera centre's path, metres.
    final_feature_error : float
        ``|s - s*|`` at the last step, unitless.
    final_image_error_px : float
        Largest distance of a point from its goal at the last step, px.
    final_nu : float
        eq. 9 at the last command, when the reference Jacobian was recorded.
    wall_time_s : float
        Wall time of the run alone, seconds.
    summary : dict
        The whole summary, as written to ``summary.json``.
    arrays : dict or None
        The record's arrays (``record.npz``), when the run was asked to keep them.
    """

    label: str
    status: str
    reason: str
    converged: bool
    iterations: int
    explorations: int
    final_position_error_m: float
    final_rotation_error_deg: float
    max_retreat_m: float
    points_left_image: bool
    path_length_m: float
    final_feature_error: float
    final_image_error_px: float
    final_nu: float
    wall_time_s: float
    tags: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    arrays: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_summary(cls, summary: dict[str, Any], label: str = "", tags: dict[str, Any] | None = None,
                     arrays: dict[str, Any] | None = None) -> "Row":
        """The row of a run's summary (as :meth:`uvservo.sim.RunRecord.summary` gives it, or read back from JSON).

        Raises
        ------
        TypeError, ValueError
            A summary whose values are not of the types a run writes.
        """
        if not isinstance(summary, dict):
            raise TypeError(f"a run summary is a JSON object; got {type(summary).__name__}")
        status, reason = summary.get("status", ""), summary.get("reason", "")
        if not isinstance(status, str) or not isinstance(reason, str):
            raise TypeError(f"'status' and 'reason' are text; got {status!r} and {reason!r}")
        counts = [summary.get("iterations", 0), summary.get("explorations", 0)]
        if any(isinstance(c, bool) or not isinstance(c, int) for c in counts):
            raise TypeError(f"'iterations' and 'explorations' are whole numbers; got {counts}")
        return cls(
            label=label,
            status=status,
            reason=reason,
            converged=bool(summary.get("converged")),
            iterations=counts[0],
            explorations=counts[1],
            final_position_error_m=number(summary.get("final_position_error_m")),
            final_rotation_error_deg=number(summary.get("final_rotation_error_deg")),
            max_retreat_m=number(summary.get("max_retreat_m")),
            points_left_image=bool(summary.get("points_left_image", False)),
            path_length_m=number(summary.get("path_length_m")),
            final_feature_error=number(summary.get("final_feature_error")),
            final_image_error_px=number(summary.get("final_image_error_px")),
            final_nu=number(summary.get("final_jacobian_error_nu")),
            wall_time_s=number(summary.get("wall_time_s")),
            tags=dict(tags or {}),
            summary=summary,
            arrays=arrays,
        )

    # ------------------------------------------------------------ derived columns
    @property
    def position_error_mm(self) -> float:
        return 1e3 * self.final_position_error_m

    @property
    def max_retreat_mm(self) -> float:
        """``max_retreat_m`` in millimetres, as ``uvservo run`` reports it."""
        return 1e3 * self.max_retreat_m

    @property
    def rotation_error_deg(self) -> float:
        return self.final_rotation_error_deg

    @property
    def feature_error(self) -> float:
        return self.final_feature_error

    @property
    def points_stayed_in_view(self) -> bool:
        return not self.points_left_image

    @property
    def config(self) -> dict[str, Any]:
        """The resolved config the run used (from its summary)."""
        return self.summary.get("config") or {}

    @property
    def components(self) -> str:
        """``feature / estimator / control`` names."""
        cfg = self.config
        return " / ".join(str((cfg.get(t) or {}).get("name", "?")) for t in ("feature", "estimator", "control"))

    @property
    def estimator(self) -> str:
        return (self.config.get("estimator") or {}).get("name", "")

    @property
    def beta(self) -> float:
        return number((self.config.get("control") or {}).get("beta"))

    def get(self, name: str, default: Any = None) -> Any:
        """A column by name: a tag, a field or a derived column."""
        tags = self.__dict__.get("tags") or {}
        if name in tags:
            return tags[name]
        try:
            return object.__getattribute__(self, name)
        except AttributeError:
            return default

    def __getattr__(self, name: str) -> Any:
        tags = self.__dict__.get("tags")
        if tags is not None and name in tags:
            return tags[name]
        raise AttributeError(f"{type(self).__name__} has no column '{name}'")

    def __getitem__(self, name: str) -> Any:
        missing = object()
        value = self.get(name, missing)
        if value is missing:
            raise KeyError(name)
        return value


@dataclass(frozen=True)
class Job:
    """One run to make: a config and what to keep of it.

    Attributes
    ----------
    config : dict or path
        A config mapping (resolved: its tables as the run takes them), or a
        config file.
    overrides : tuple of str
        ``--set`` items applied to it, in order (``run.progress = false`` last).
    label : str
        The row's label.
    tags : dict
        The row's tags.
    records : bool or tuple of str
        Keep the record's arrays in the row: all of them, or these keys.
    source : str
        How messages name the config.
    """

    config: Any
    overrides: tuple[str, ...] = ()
    label: str = ""
    tags: dict[str, Any] = field(default_factory=dict)
    records: bool | tuple[str, ...] = False
    source: str = "config"


def _mapping(config: Any, overrides: Sequence[str], source: str) -> tuple[dict[str, Any], str]:
    if isinstance(config, dict):
        return apply_overrides(config, [*overrides, "run.progress=false"]), source
    path = Path(config)
    return apply_overrides(read_toml(path), [*overrides, "run.progress=false"]), f"config '{path}'"


def resolve(config: Any, overrides: Sequence[str] = (), source: str = "config") -> tuple[dict[str, Any], Any]:
    """The mapping and the validated config a run of ``config`` with ``overrides`` uses."""
    data, where = _mapping(config, overrides, source)
    return data, parse_config(data, source=where)


def run(config: Any, overrides: Sequence[str] = (), *, label: str = "", tags: dict[str, Any] | None = None,
        records: bool | tuple[str, ...] = False, source: str = "config") -> Row:
    """Run ``config`` (a mapping or a file) with ``overrides`` on its scenario, without progress output; its row.

    The row's summary is the record's, with ``wall_time_s`` (seconds, the
    run alone) added.

    Raises
    ------
    ConfigError, RegistryError
        An invalid config or component.
    """
    from uvservo.pipeline import Pipeline

    _, cfg = resolve(config, overrides, source)
    pipeline = Pipeline.from_config(cfg)
    t0 = time.perf_counter()
    record = pipeline.run(cfg.scenario)
    wall = time.perf_counter() - t0
    summary = record.summary()
    summary["wall_time_s"] = wall
    arrays = None
    if records:
        arrays = record.arrays()
        if not isinstance(records, bool):
            arrays = {k: v for k, v in arrays.items() if k in records}
    return Row.from_summary(summary, label, tags, arrays)


def run_jobs(jobs: Sequence[Job]) -> list[Row]:
    """Run ``jobs`` in order; their rows.

    A run ended by Ctrl-C (status ``interrupted``) is not a result: the
    batch stops there with KeyboardInterrupt, so that it is run again.
    """
    out = []
    for job in jobs:
        row = run(job.config, job.overrides, label=job.label, tags=job.tags, records=job.records, source=job.source)
        if row.status == "interrupted":
            raise KeyboardInterrupt
        out.append(row)
    return out


def run_all(jobs: Sequence[Job], executor: Any = None) -> list[Row]:
    """Run ``jobs`` on ``executor`` (an :class:`~uvservo.study.execute.Executor`; default this process); their rows, in the jobs' order.

    The jobs go to the workers in batches (:func:`~uvservo.study.execute.chunks`).
    Each row depends on its job alone, so every executor gives the same rows.

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C, or a run that ended ``interrupted``.
    concurrent.futures.process.BrokenProcessPool
        A worker process died.
    """
    from uvservo.study.execute import Executor, chunks

    executor = executor if executor is not None else Executor()
    jobs = list(jobs)
    workers = executor.workers if executor.parallel else 1
    batches = chunks(jobs, max(1, len(jobs) // (8 * workers)), workers) if executor.parallel else [jobs]
    starts = [0]
    for batch in batches:
        starts.append(starts[-1] + len(batch))
    rows: list[Row | None] = [None] * len(jobs)

    def on_done(i: int, batch_rows: list[Row]) -> None:
        rows[starts[i] : starts[i] + len(batch_rows)] = batch_rows

    executor.run(run_jobs, batches, on_done)
    return rows  # type: ignore[return-value]


def finite(value: Any) -> bool:
    """True for a finite number."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
