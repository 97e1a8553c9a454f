"""Run a sweep: the plan's pending trials on the study executor, stored as they finish, then the report.

Part of :mod:`uvservo.study` (the sweep file is :mod:`~uvservo.study.spec`,
the trials :mod:`~uvservo.study.plan`, the per-trial files
:mod:`~uvservo.study.store`, the rows and the summary
:mod:`~uvservo.study.report`).

Outputs under ``OUT``: ``trials/<ID>/summary.json`` per trial (and
``record.npz`` with ``records=True``), written by the process that collects
the results; ``trials.csv`` (one row per finished or lost trial, floats
written exactly), ``summary.md``, ``summary.json`` (per-method statistics),
``methods/<name>.toml`` (each method's pipeline config, the scenario aside)
and ``figures/``. Every file is written atomically
(:func:`uvservo.output.write_file`).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

from uvservo.errors import ConfigError
from uvservo.study.core import Row, json_dumps, run_jobs
from uvservo.study.execute import chunks
from uvservo.study.plan import Sweep, Trial
from uvservo.study.report import (
    LOST,
    ROW_FIELDS,
    SweepProgress,
    bins,
    lost_row,
    markdown_summary,
    method_statistics,
    trials_csv,
)
from uvservo.study.store import check_out, store_trial, stored_row, write_methods

__all__ = ["SweepOutcome", "run_sweep", "Rerun", "rerun_trial", "chunks"]


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: the rows of every finished or lost trial (sweep order) and how many ran now."""

    rows: list[Row]
    total: int
    ran: int
    done_before: int
    interrupted: bool = False
    wall_time_s: float = 0.0
    statistics: list[dict[str, Any]] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)

    @property
    def finished(self) -> int:
        """Trials with a result (the lost ones are not)."""
        return len(self.rows) - len(self.lost)

    @property
    def complete(self) -> bool:
        return self.finished == self.total

    @property
    def component_errors(self) -> int:
        """Trials that ended ``component_error`` (a component raised an unexpected error)."""
        return sum(r.status == "component_error" for r in self.rows)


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
    on_result: Callable[[Row], None] | None = None,
) -> SweepOutcome:
    """Run every trial of ``sweep`` not finished in ``out`` before; write the per-trial files, the CSV, summary and figures.

    Parameters
    ----------
    sweep : the sweep
    out : its results directory (a directory holding anything but a sweep's files is refused)
    workers : processes, or the workers of a Dask ``LocalCluster`` with ``dask_local``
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
    ``interrupted``. A signal while the final files are written is held until
    they are complete, and reported the same way. A worker process that dies
    loses its trials: they are rows of status ``worker_lost``, counted as
    failures and named in ``summary.md``, and not stored (running again runs
    them). Running again resumes.
    """
    from uvservo.study.execute import Executor, held_signals

    executor = Executor(workers, scheduler, dask_local, stream)
    if limit is not None and limit < 0:
        raise ConfigError(f"--limit takes a number of trials >= 0; got {limit}")
    stream = stream or sys.stderr
    out = Path(out)
    sweep.validate()
    check_out(out)
    trials = sweep.trials()
    write_methods(sweep, out, sweep.methods)

    criteria = sweep.spec.criteria
    by_id = {t.id: t for t in trials}
    rows: dict[str, Row] = {}
    pending: list[Trial] = []
    hashes = {t.id: sweep.config_hash(t) for t in trials}
    damaged = []
    for t in trials:
        row, why = stored_row(t, out / "trials" / t.id / "summary.json", hashes[t.id], criteria)
        if row is not None:
            rows[t.id] = row
        else:
            pending.append(t)
            if why:
                damaged.append(f"{t.id}: {why}")
    for note in damaged[:10]:
        print(f"  running again {note}", file=stream, flush=True)
    if len(damaged) > 10:
        print(f"  ... and {len(damaged) - 10} more damaged trial files, run again", file=stream, flush=True)
    done_before = len(rows)
    if limit is not None:
        pending = pending[:limit]
    where = executor.describe()
    print(
        f"sweep {sweep.path}: {len(trials)} trials ({len(sweep.goals)} scenarios x {len(sweep.conditions)} condition(s) x "
        f"{len(sweep.methods)} method(s)); {done_before} finished before, running {len(pending)} in {where}",
        file=stream,
        flush=True,
    )
    progress = SweepProgress(len(trials), done_before, stream)
    jobs = [sweep.job(t, records) for t in pending]
    size = max(1, min(8, len(jobs) // (4 * workers))) if executor.parallel else 1
    batches = chunks(jobs, size, workers) if executor.parallel else chunks(jobs, 1)
    lost: list[str] = []

    def on_done(i: int, results: list[Row]) -> None:
        for row in results:
            t = by_id[row.tags["trial"]]
            rows[t.id] = stored = store_trial(t, row, hashes[t.id], out, criteria)
            progress.advance()
            if on_result is not None:
                on_result(stored)

    def on_lost(i: int, reason: str) -> None:
        for job in batches[i]:
            t = by_id[job.tags["trial"]]
            if t.id not in rows:
                rows[t.id] = lost_row(t, reason)
                lost.append(t.id)

    interrupted = False
    t0 = time.perf_counter()
    try:
        executor.run(run_jobs, batches, on_done, on_lost)
    except KeyboardInterrupt:
        interrupted = True
    with held_signals() as held:
        progress.close()
        wall = time.perf_counter() - t0
        ordered = [rows[t.id] for t in trials if t.id in rows]
        outcome = SweepOutcome(ordered, len(trials), len(rows) - done_before - len(lost), done_before, interrupted, wall,
                               lost=[t.id for t in trials if t.id in set(lost)])
        outcome.statistics = method_statistics(ordered, list(sweep.methods), len(sweep.conditions))
        _write_report(sweep, out, outcome, command, where, figures)
        # the report too: a signal now is noted, and said, but cannot cut the lines short
        outcome.interrupted = outcome.interrupted or held.received is not None
        if lost:
            print(f"lost {len(lost)} trial(s) with a worker process that died ({', '.join(outcome.lost[:5])}"
                  f"{', ...' if len(lost) > 5 else ''}): counted as failures '{LOST}'; run the same command to run them",
                  file=stream, flush=True)
        if outcome.interrupted:
            print(
                f"interrupted: {outcome.finished} of {len(trials)} trials are finished and kept; run the same command to resume",
                file=stream,
                flush=True,
            )
        print(
            f"wrote {out / 'trials.csv'}, {out / 'summary.md'}" + (f" and {out / 'figures'}" if figures and ordered else "")
            + f" ({wall:.1f} s for {outcome.ran} trial(s))",
            file=stream,
            flush=True,
        )
    outcome.interrupted = outcome.interrupted or held.received is not None
    return outcome


def _write_report(sweep: Sweep, out: Path, outcome: SweepOutcome, command: str, where: str, figures: bool) -> None:
    from uvservo.output import write_file

    ordered = outcome.rows
    write_file(out, "trials.csv", trials_csv(ordered))
    write_file(out, "summary.md", markdown_summary(sweep, ordered, command, outcome.wall_time_s, where))
    stats = {"sweep": str(sweep.path), "trials": outcome.total, "finished": outcome.finished, "lost": outcome.lost,
             "criteria": sweep.spec.criteria.describe(), "methods": outcome.statistics}
    write_file(out, "summary.json", json_dumps(stats, indent=1) + "\n")
    if figures and ordered:
        from uvservo.study.figures import iterations_by_roll_figure, save, success_by_roll_figure

        def write(rel, data):
            return write_file(out / "figures", rel, data)

        save(success_by_roll_figure(sweep, bins, ordered), write, "success_by_roll")
        save(iterations_by_roll_figure(sweep, ordered), write, "iterations_by_roll")


# ---------------------------------------------------------------- one trial again
@dataclass
class Rerun:
    """One trial run again: its row now, its stored row (None if not run before), the fields that differ, the command."""

    trial: Trial
    row: Row
    stored: Row | None
    differences: list[str]
    command: str
    directory: Path

    @property
    def reproduces(self) -> bool:
        return self.stored is not None and not self.differences


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def rerun_trial(sweep: Sweep, trial_id: str, out: str | Path) -> Rerun:
    """Run trial ``trial_id`` again alone; write its record into ``out/reruns/<ID>/`` and compare with ``out/trials/<ID>``.

    Every field of the row but ``wall_time_s`` is compared.
    """
    from uvservo.study.core import run

    out = Path(out)
    trial = sweep.trial(trial_id)
    sweep.validate()
    check_out(out)
    write_methods(sweep, out, [trial.method])
    job = sweep.job(trial, records=True)
    fresh = run(job.config, job.overrides, label=job.label, tags=job.tags, records=True, source=job.source)
    row = store_trial(trial, fresh, sweep.config_hash(trial), out, sweep.spec.criteria, where="reruns")
    stored, _ = stored_row(trial, out / "trials" / trial.id / "summary.json", sweep.config_hash(trial), sweep.spec.criteria)
    diffs = []
    if stored is not None:
        diffs = [f"{k}: stored {stored[k]!r}, now {row[k]!r}" for k in ROW_FIELDS if k != "wall_time_s" and not _same(stored[k], row[k])]
    return Rerun(trial, row, stored, diffs, sweep.command(trial, out), out / "reruns" / trial.id)
