"""Helpers for sweeps over configs: run one, reduce it to its outcome, tabulate.

Used by the comparison scripts under ``benchmarks/`` and ``examples/``::

    from uvservo.experiments import Outcome, markdown_table, run_config
    record = run_config("examples/configs/trifocal_f.toml", ["estimator.name=broyden"])
    print(markdown_table([Outcome.from_record(record, "F", "broyden")]))
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from uvservo.config import load_config
from uvservo.sim import RunRecord

__all__ = ["PAPER_EXPERIMENTS", "median_time_us", "Outcome", "run_config", "markdown_table", "failures", "format_number"]

#: the paper's experiments as (label, config stem under examples/configs, overrides)
PAPER_EXPERIMENTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("B", "trifocal_b", ()),
    ("C", "trifocal_c", ()),
    ("D", "trifocal_d", ()),
    ("E", "trifocal_e", ()),
    ("F", "trifocal_f", ()),
)


def median_time_us(fn, repeats: int, warmup: int = 20) -> float:
    """Median wall time of ``fn()`` in microseconds, over ``repeats`` calls after ``warmup``."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def run_config(path: str | Path, overrides: Sequence[str] = ()) -> RunRecord:
    """Run the pipeline config at ``path`` with ``--set``-style ``overrides``, without progress output."""
    from uvservo.pipeline import Pipeline

    config = load_config(path, ["run.progress=false", *overrides])
    return Pipeline.from_config(config).run(config.scenario)


@dataclass
class Outcome:
    """The measured outcome of one run, labelled by experiment and by the component varied."""

    experiment: str
    component: str
    status: str
    reason: str
    iterations: int
    explorations: int
    position_error_mm: float
    rotation_error_deg: float
    max_retreat_m: float
    points_left_image: bool

    @classmethod
    def fields_of(cls, record: RunRecord, experiment: str, component: str) -> dict:
        """The outcome's fields from ``record`` (for subclasses that add their own)."""
        return dict(
            experiment=experiment,
            component=component,
            status=record.status,
            reason=record.reason,
            iterations=record.iterations,
            explorations=len(record.explorations),
            position_error_mm=1e3 * record.final_position_error_m,
            rotation_error_deg=record.final_rotation_error_deg,
            max_retreat_m=record.max_retreat_m,
            points_left_image=record.points_left_image,
        )

    @classmethod
    def from_record(cls, record: RunRecord, experiment: str, component: str) -> "Outcome":
        return cls(**cls.fields_of(record, experiment, component))


def format_number(x: float, digits: int) -> str:
    """``x`` with ``digits`` decimals; ``n/a`` when not finite."""
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


def markdown_table(outcomes: Iterable[Outcome], component_header: str = "component") -> str:
    """A Markdown table with one row per outcome; statuses other than converged in bold."""
    lines = [
        f"| experiment | {component_header} | status | iterations | explorations | position error (mm) "
        "| rotation error (deg) | max retreat (m) | points left image |",
        "|" + "---|" * 3 + "---:|" * 5 + "---|",
    ]
    for r in outcomes:
        status = "converged" if r.status == "converged" else f"**{r.status}**"
        lines.append(
            f"| {r.experiment} | {r.component} | {status} | {r.iterations} | {r.explorations} "
            f"| {format_number(r.position_error_mm, 3)} | {format_number(r.rotation_error_deg, 4)} | {format_number(r.max_retreat_m, 3)} "
            f"| {'yes' if r.points_left_image else 'no'} |"
        )
    return "\n".join(lines)


def failures(outcomes: Iterable[Outcome]) -> str:
    """A bullet list of the runs that did not converge, with their reasons."""
    return "\n".join(
        f"- {r.experiment}, {r.component}: `{r.status}`: {r.reason}" for r in outcomes if r.status != "converged"
    )
