"""Reproduce the paper's experiments (section IV, Figs. 2-8) with one call: runs, figures, summary table.

``uvservo reproduce --out results`` runs, on the kinematic PUMA 560 with a
pinhole camera (``robot="kinematic"``) or in PyBullet from rendered images
(``robot="pybullet"``):

- experiments B-F (``trifocal_[b-f].toml`` of :func:`default_configs`; D
  pivots on the target), the paper's Figs. 3-5, 7 and 8;
- Fig. 6: D with beta 0.1 and 0.9;
- F with beta 0 and 1 besides its 0.05 (section IV-F: beta 1 fails);
- nu (eq. 9) per iteration on F for each estimator, against the reference
  Jacobian measured by exploratory motions at every step.

Each run is written whole to ``OUT/runs/<key>/`` (``record.npz`` and
``summary.json`` swapped in together) as it finishes. A second call resumes:
a run is reused when its summary holds the hash of the same resolved config
(every component's parameters with their defaults, the run settings and the
scenario) and the same uvservo version; any other run is run again. At the
end ``OUT`` is replaced whole by the runs asked for, the figures
(``figures/``, PNG and SVG) and the table (``summary.md``, ``summary.csv``),
so that nothing of an earlier call is left beside them.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, TextIO

from uvservo.errors import ConfigError
from uvservo.study.core import Interrupted, Job, Row, config_hash, json_dumps, resolve, run_jobs
from uvservo.study.tables import Column, csv_table, markdown_table

__all__ = [
    "Experiment",
    "EXPERIMENTS",
    "PAPER_EXPERIMENTS",
    "NU_ESTIMATORS",
    "ROBOTS",
    "CONFIGS",
    "Interrupted",
    "default_configs",
    "experiments",
    "expected_hash",
    "reproduce",
    "markdown_summary",
    "doc_table",
    "doc_markers",
    "update_doc",
]


def default_configs() -> Path:
    """The directory of the paper's configs: the package's ``_configs`` in a wheel, else the checkout's ``examples/configs``."""
    from importlib.resources import files

    packaged = files("uvservo") / "_configs"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[3] / "examples" / "configs"


#: where the paper's configs are read from by default
CONFIGS = default_configs()

#: the paper's experiments as (label, config stem, overrides), for the tables of the example scripts
PAPER_EXPERIMENTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("B", "trifocal_b", ()),
    ("C", "trifocal_c", ()),
    ("D", "trifocal_d", ()),
    ("E", "trifocal_e", ()),
    ("F", "trifocal_f", ()),
)


@dataclass(frozen=True)
class Experiment:
    """One run of the reproduction.

    ``key`` names its directory and figure; ``stem`` is the config under
    ``examples/configs``; ``overrides`` are ``--set`` items; ``paper`` is
    what the paper reports (``"converges"``, ``"fails"``, or ``""`` where it
    reports nothing); ``figure`` the paper's figure it corresponds to.
    """

    key: str
    label: str
    stem: str
    overrides: tuple[str, ...] = ()
    paper: str = "converges"
    figure: str = ""


_D = ("scenario.pivot='target'",)  # the paper's D rotates about the target (the config's pivot, made explicit)
_FIG6 = ("control.max_joint_speed_rad_s=0.2",)

#: the paper's experiments and their variants, in the order they are run
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("B", "B: translation [5.4, 5.4, -5.4] cm", "trifocal_b", figure="Fig. 3"),
    Experiment("C", "C: 17.9 cm along z", "trifocal_c", figure="Fig. 4"),
    Experiment("D", "D: general motion, about the target", "trifocal_d", _D, figure="Fig. 5"),
    # Fig. 6 compares beta on D with joint speeds capped at 0.2 rad/s: at the default 0.5 rad/s,
    # beta = 0.9 swings a point out of the image within four steps (the row after them)
    Experiment("D_beta0.1", "D, beta = 0.1", "trifocal_d", (*_D, *_FIG6, "control.beta=0.1"), figure="Fig. 6 (left)"),
    Experiment("D_beta0.9", "D, beta = 0.9", "trifocal_d", (*_D, *_FIG6, "control.beta=0.9"), figure="Fig. 6 (right)"),
    Experiment(
        "D_beta0.9_fast", "D, beta = 0.9, joint speed 0.5 rad/s", "trifocal_d", (*_D, "control.beta=0.9"), paper="", figure="Fig. 6 (right)"
    ),
    Experiment("E", "E: 85 deg about and 25 cm along z", "trifocal_e", figure="Fig. 7"),
    Experiment("F", "F: 170 deg about and 50 cm along z", "trifocal_f", figure="Fig. 8"),
    Experiment("F_beta0", "F, beta = 0", "trifocal_f", ("control.beta=0",), figure="IV-F text"),
    Experiment("F_beta1", "F, beta = 1", "trifocal_f", ("control.beta=1",), paper="fails", figure="IV-F text"),
)

#: the estimators whose nu (eq. 9) is measured on F
NU_ESTIMATORS: tuple[str, ...] = ("least-squares", "robust", "broyden", "rls", "kalman")

#: overrides that put every experiment on a robot; "pybullet" renders the target in PyBullet and
#: finds the markers with `blobs`, with the camera and run settings of examples/configs/reference.toml
#: (1000 x 1000 px, f = 800 px; the tolerance and exploration step set for rendered centroids, which the
#: noise measured at teaching does not fully describe). At 500 x 500 px (f = 400 px) the rendering error is
#: a larger share of the image motion: E loses markers and D at beta 0.1 runs into a joint limit.
ROBOTS: dict[str, tuple[str, ...]] = {
    "kinematic": (),
    "pybullet": (
        "robot.name='pybullet-puma560'",
        "camera.name='pybullet-camera'",
        "extractor.name='blobs'",
        "camera.focal_length_px=800",
        "run.tolerance_px=0.3",
        "run.settle_steps=3",
        "run.exploration_step_rad=0.02",
        "run.path='image-spiral'",
        "run.max_iterations=600",
    ),
}


#: overrides of the nu runs by robot: on PyBullet every step renders 13 images (the step's and the reference
#: Jacobian's), so the nu runs stop after 200 iterations
NU_ROBOT_OVERRIDES: dict[str, tuple[str, ...]] = {"kinematic": (), "pybullet": ("run.max_iterations=200",)}


def experiments(nu: bool = True) -> list[Experiment]:
    """The runs of the reproduction: :data:`EXPERIMENTS`, then F with nu recorded for each of :data:`NU_ESTIMATORS`."""
    out = list(EXPERIMENTS)
    if nu:
        for name in NU_ESTIMATORS:
            out.append(
                Experiment(
                    f"nu_{name}",
                    f"F, nu of {name}",
                    "trifocal_f",
                    (f"estimator.name='{name}'", "run.record_reference_jacobian=true", "run.record_jacobian=true"),
                    paper="",
                    figure="eq. 9",
                )
            )
    return out


def _overrides(exp: Experiment, robot: str) -> list[str]:
    if robot not in ROBOTS:
        raise ConfigError(f"reproduce --robot must be one of {', '.join(ROBOTS)}; got '{robot}'")
    extra = NU_ROBOT_OVERRIDES.get(robot, ()) if exp.key.startswith("nu_") else ()
    return ["run.progress=false", *ROBOTS[robot], *exp.overrides, *extra]




def _as_in_paper(paper: str, converged: bool) -> str:
    if paper == "converges":
        return "yes" if converged else "no"
    if paper == "fails":
        return "yes" if not converged else "no"
    return ""


def _tags(exp: Experiment) -> dict[str, Any]:
    return {"key": exp.key, "experiment": exp.label, "figure": exp.figure, "paper": exp.paper}


def _row(exp: Experiment, row: Row) -> Row:
    row.tags.update(_tags(exp), as_in_paper=_as_in_paper(exp.paper, row.converged))
    return row


def expected_hash(exp: Experiment, robot: str, configs: Path = CONFIGS) -> str:
    """The resume key of ``exp`` on ``robot``: a hash of its whole resolved config and the uvservo version.

    Raises
    ------
    ConfigError, RegistryError
        A missing config or an invalid override.
    """
    from uvservo import __version__
    from uvservo.pipeline import Pipeline

    _, cfg = resolve(configs / f"{exp.stem}.toml", _overrides(exp, robot))
    return config_hash(Pipeline.from_config(cfg).resolved_config(cfg.scenario), __version__)


def _finished(exp: Experiment, runs_dir: Path, expected: str) -> Row | None:
    """The stored row when ``exp`` was run before with the very config of ``expected`` (and the same version)."""
    d = runs_dir / exp.key
    if not (d / "record.npz").is_file() or (d / "record.npz").is_symlink():
        return None
    try:
        summary = json.loads((d / "summary.json").read_text())
        stored = summary.get("reproduce") or {}
        if stored.get("config_hash") != expected or summary.get("status") not in _STATUSES or summary["status"] == "interrupted":
            return None
        if config_hash(summary["config"], summary["uvservo_version"]) != expected:  # the summary was edited
            return None
        return _row(exp, Row.from_summary(summary, exp.key))
    except (OSError, ValueError, TypeError, KeyError, AttributeError, RecursionError):
        return None


def _statuses() -> tuple[str, ...]:
    from uvservo.record import STATUSES

    return STATUSES


_STATUSES = _statuses()

#: the files and directories a reproduction writes into OUT
_OURS = {"runs", "figures", "summary.md", "summary.csv"}


def _check_out(out: Path, overwrite: bool) -> bool:
    """Whether ``out`` holds a reproduction to resume; ConfigError for a directory of something else without ``overwrite``."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        from uvservo.output import OutputDir

        OutputDir(out, overwrite)  # raises the ConfigError that says what is wrong
    if not out.is_dir():
        return False
    held = sorted(p.name for p in out.iterdir())
    foreign = [n for n in held if n not in _OURS or (n == "runs" and not (out / n).is_dir())]
    if foreign and not overwrite:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ConfigError(
            f"--out {out}: holds files that are not a reproduction's ({shown}); give a new or empty directory, "
            "or --overwrite to replace its contents"
        )
    return bool(held) and not overwrite


def reproduce(
    out: str | Path,
    robot: str = "kinematic",
    only: Sequence[str] | None = None,
    nu: bool = True,
    workers: int = 1,
    figures: bool = True,
    stream: TextIO | None = None,
    configs: Path = CONFIGS,
    overwrite: bool = False,
) -> list[Row]:
    """Run every experiment not finished before, write the figures and the summary table; the table's rows.

    Parameters
    ----------
    out : directory of the results (``runs/``, ``figures/``, ``summary.md``, ``summary.csv``)
    robot : ``"kinematic"`` or ``"pybullet"`` (see :data:`ROBOTS`)
    only : keys of the experiments to run (default: all of :func:`experiments`)
    nu : also run F with nu recorded for every estimator of :data:`NU_ESTIMATORS`
    workers : processes running experiments side by side (>= 1)
    figures : write the figures (needs matplotlib)
    stream : where progress goes (default: standard error)
    configs : directory of ``trifocal_[b-f].toml``
    overwrite : start afresh in an ``out`` that holds files (nothing is reused)

    Raises
    ------
    ConfigError, RegistryError
        A bad robot, experiment, worker count, config or ``out``; before anything runs.
    Interrupted
        Ctrl-C or SIGTERM: the finished runs are kept in ``out/runs``.
    OutputError
        Files that could not be written.
    """
    from uvservo.output import OutputDir
    from uvservo.study.execute import Executor, held_signals

    executor = Executor(workers)
    stream = stream or sys.stderr
    out = Path(out)
    runs_dir = out / "runs"
    todo = experiments(nu)
    if only:
        unknown = sorted(set(only) - {e.key for e in todo})
        if unknown:
            raise ConfigError(f"unknown experiment(s) {', '.join(unknown)}; expected some of {', '.join(e.key for e in todo)}")
        todo = [e for e in todo if e.key in set(only)]
    if not (configs / "trifocal_b.toml").is_file():
        raise ConfigError(
            f"reproduce needs the paper's configs (trifocal_b.toml ... trifocal_f.toml) in '{configs}'; "
            "pass --configs DIR (examples/configs of the uvservo repository)"
        )
    resume = _check_out(out, overwrite)
    hashes = {exp.key: expected_hash(exp, robot, configs) for exp in todo}  # a bad robot or config fails here
    total = len(todo)
    rows: dict[str, Row] = {}
    pending = []
    t_start = time.perf_counter()
    for i, exp in enumerate(todo, 1):
        done = _finished(exp, runs_dir, hashes[exp.key]) if resume else None
        if done is not None:
            rows[exp.key] = done
            print(f"[{i:>2}/{total}] {exp.key:<18} done before: {_outcome(done)}", file=stream, flush=True)
        else:
            pending.append(exp)
    count = total - len(pending)

    def on_done(i: int, result: list[Row]) -> None:
        nonlocal count
        exp, row = pending[i], result[0]
        summary = dict(row.summary)
        config = summary.pop("config")
        summary["reproduce"] = {"key": exp.key, "experiment": exp.label, "robot": robot, "config": exp.stem,
                                "overrides": _overrides(exp, robot), "config_hash": hashes[exp.key]}
        summary["config"] = config
        run_dir = OutputDir(runs_dir / exp.key, overwrite=True)
        with run_dir:
            run_dir.write("record.npz", lambda f: _savez(f, row.arrays))
            run_dir.write("summary.json", json_dumps(summary) + "\n")
            run_dir.commit()
        row.arrays, row.summary = None, summary
        rows[exp.key] = _row(exp, row)
        count += 1
        print(f"[{count:>2}/{total}] {exp.key:<18} {_outcome(row)}", file=stream, flush=True)

    if pending:
        print(f"running {len(pending)} of {total} experiments on the {robot} robot ({executor.describe()})", file=stream, flush=True)
    jobs = [[Job(configs / f"{e.stem}.toml", tuple(_overrides(e, robot)), e.key, {}, True)] for e in pending]
    try:
        executor.run(run_jobs, jobs, on_done)
    except KeyboardInterrupt:
        raise Interrupted(len(rows), total, False) from None
    ordered = [rows[e.key] for e in todo]
    with held_signals() as held:
        target = OutputDir(out, overwrite=True)
        with target:
            for exp in todo:  # the runs of this reproduction, and nothing else
                for name in ("record.npz", "summary.json"):
                    _link(runs_dir / exp.key / name, target.path(f"runs/{exp.key}/{name}"))
            if figures:
                written = write_figures(out, todo, robot, write=lambda rel, data: target.write(f"figures/{rel}", data))
                print(f"wrote {len(written)} figure files in {out / 'figures'}", file=stream, flush=True)
            target.write("summary.md", markdown_summary(ordered, robot))
            target.write("summary.csv", csv_table(ordered, CSV_COLUMNS, ("True", "False")))
            target.commit()
    print(f"wrote {out / 'summary.md'} and {out / 'summary.csv'} ({time.perf_counter() - t_start:.1f} s)", file=stream, flush=True)
    if held.received:
        raise Interrupted(total, total, True)
    return ordered


def _savez(f, arrays) -> None:
    import numpy as np

    np.savez_compressed(f, **arrays)


def _link(src: Path, dst: Path) -> None:
    """``dst`` as a hard link of ``src`` (a copy where links are not possible)."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _outcome(row: Row) -> str:
    wall = row.wall_time_s
    return f"{row.status} after {row.iterations} iterations" + (f" ({wall:.1f} s)" if wall == wall else "")


def write_figures(out: str | Path, todo: Sequence[Experiment], robot: str = "kinematic", write=None) -> list[str]:
    """The figures of the finished runs among ``todo`` (read from ``out/runs``), through ``write(relative, bytes)``.

    By default they go to ``out/figures`` (each file written atomically). See
    :func:`uvservo.study.figures.reproduction_figures` for the files.
    """
    from uvservo.output import write_file
    from uvservo.plotting import RunData
    from uvservo.study.figures import reproduction_figures

    out = Path(out)
    if write is None:
        def write(rel, data):
            return write_file(out / "figures", rel, data)

    runs: dict[str, RunData] = {}
    for exp in todo:
        d = out / "runs" / exp.key
        if (d / "summary.json").is_file():
            runs[exp.key] = RunData.load(d, exp.label)
    where = "PyBullet, rendered images" if robot == "pybullet" else "kinematic PUMA 560, pinhole camera"
    return reproduction_figures(runs, todo, where, write)


#: the summary table (header, row column, format)
COLUMNS = (
    Column("experiment", "experiment"),
    Column("paper", "figure"),
    Column("estimator", "estimator"),
    Column("beta", "beta", "g"),
    Column("paper reports", "paper"),
    Column("status", "status"),
    Column("converged", "converged", "b"),
    Column("as in paper", "as_in_paper"),
    Column("iterations", "iterations", "d"),
    Column("exploration episodes", "explorations", "d"),
    Column("position error (mm)", "position_error_mm", ".3f"),
    Column("rotation error (deg)", "rotation_error_deg", ".4f"),
    Column("feature error |s - s*|", "feature_error", ".2e"),
    Column("camera path (m)", "path_length_m", ".3f"),
    Column("max retreat (m)", "max_retreat_m", ".3f"),
    Column("points stayed in view", "points_stayed_in_view", "b"),
    Column("final nu", "final_nu", ".3g", missing=""),
    Column("wall time (s)", "wall_time_s", ".1f"),
)
#: the columns of summary.csv
CSV_COLUMNS = (
    "key", "experiment", "figure", "estimator", "beta", "paper", "status", "converged", "as_in_paper", "iterations",
    "explorations", "position_error_mm", "rotation_error_deg", "feature_error", "path_length_m", "max_retreat_m",
    "points_stayed_in_view", "final_nu", "wall_time_s", "reason",
)
#: the table of docs/reproduction.md: the deterministic columns (no wall time)
DOC_COLUMNS = tuple(c for c in COLUMNS if c.name not in ("wall_time_s", "figure"))


def markdown_summary(rows: Sequence[Row], robot: str = "kinematic") -> str:
    """The summary table in Markdown, with the statuses against the paper's."""
    claimed = [r for r in rows if r.paper]
    agree = sum(r.as_in_paper == "yes" for r in claimed)
    notes = "\n".join(f"- {r.key}: `{r.status}`: {r.reason}" for r in rows if not r.converged) or "- none"
    return (
        f"# Reproduction of the paper's experiments ({robot} robot)\n\n"
        f"{agree} of {len(claimed)} runs end as the paper reports.\n\n"
        + markdown_table(rows, COLUMNS)
        + f"\n\nRuns that did not converge:\n\n{notes}\n"
    )


def doc_table(rows: Sequence[Row]) -> str:
    """The summary table without the wall time, as docs/reproduction.md shows it (the same on every run)."""
    return markdown_table(rows, DOC_COLUMNS)


def doc_markers(robot: str) -> tuple[str, str]:
    return f"<!-- uvservo reproduce --robot {robot}: begin -->", f"<!-- uvservo reproduce --robot {robot}: end -->"


def update_doc(path: str | Path, robot: str, rows: Sequence[Row]) -> None:
    """Replace the table between the ``robot``'s markers in the Markdown file ``path`` with :func:`doc_table`."""
    from uvservo.output import write_file

    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"--update-doc {path}: cannot read it ({err})") from None
    begin, end = doc_markers(robot)
    if begin not in text or end not in text:
        raise ConfigError(f"{path} has no '{begin}' ... '{end}' block to write the {robot} table into")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    write_file(path.parent, path.name, f"{head}{begin}\n{doc_table(rows)}\n{end}{tail}")
