"""Reproduce the paper's experiments (section IV, Figs. 2-8) with one call: runs, figures, summary table.

``uvservo reproduce --out results`` runs, on the kinematic PUMA 560 with a
pinhole camera (``robot="kinematic"``) or in PyBullet from rendered images
(``robot="pybullet"``):

- experiments B-F (``examples/configs/trifocal_[b-f].toml``; D pivots on
  the target), the paper's Figs. 3-5, 7 and 8;
- Fig. 6: D with beta 0.1 and 0.9;
- F with beta 0 and 1 besides its 0.05 (section IV-F: beta 1 fails);
- nu (eq. 9) per iteration on F for each estimator, against the reference
  Jacobian measured by exploratory motions at every step.

Each run is written to ``OUT/runs/<key>/`` (``record.npz`` and
``summary.json``, which marks it finished: a second call skips it); the
figures go to ``OUT/figures/`` as PNG and SVG, the table to
``OUT/summary.md`` and ``OUT/summary.csv``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np

from uvservo.config import load_config
from uvservo.errors import ConfigError
from uvservo.record import _json_default, write_atomic

__all__ = [
    "Experiment",
    "EXPERIMENTS",
    "NU_ESTIMATORS",
    "ROBOTS",
    "Row",
    "experiments",
    "run_experiment",
    "reproduce",
    "write_figures",
    "markdown_summary",
    "csv_summary",
    "doc_table",
    "doc_markers",
    "update_doc",
]

CONFIGS = Path(__file__).resolve().parents[2] / "examples" / "configs"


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


@dataclass
class Row:
    """One line of the summary table."""

    key: str
    experiment: str
    figure: str
    estimator: str
    beta: float
    paper: str
    status: str
    converged: bool
    as_in_paper: str  # "yes", "no", or "" where the paper reports nothing
    iterations: int
    explorations: int
    position_error_mm: float
    rotation_error_deg: float
    feature_error: float
    path_length_m: float
    max_retreat_m: float
    points_stayed_in_view: bool
    final_nu: float
    wall_time_s: float
    reason: str


def _overrides(exp: Experiment, robot: str) -> list[str]:
    if robot not in ROBOTS:
        raise ConfigError(f"reproduce --robot must be one of {', '.join(ROBOTS)}; got '{robot}'")
    extra = NU_ROBOT_OVERRIDES.get(robot, ()) if exp.key.startswith("nu_") else ()
    return ["run.progress=false", *ROBOTS[robot], *exp.overrides, *extra]


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def run_experiment(exp: Experiment, robot: str, runs_dir: Path, configs: Path = CONFIGS) -> dict[str, Any]:
    """Run ``exp`` on ``robot`` and write ``runs_dir/<key>/record.npz`` and ``summary.json``; returns the summary.

    The summary is the record's, with ``wall_time_s``, ``path_length_m`` and a
    ``reproduce`` entry naming the experiment, the robot and the overrides.
    """
    from uvservo.pipeline import Pipeline
    from uvservo.plotting import path_length_m

    overrides = _overrides(exp, robot)
    config = load_config(configs / f"{exp.stem}.toml", overrides)
    t0 = time.perf_counter()
    record = Pipeline.from_config(config).run(config.scenario)
    wall = time.perf_counter() - t0
    summary = record.summary()
    config_dict = summary.pop("config")
    summary["wall_time_s"] = wall
    summary["path_length_m"] = path_length_m(np.asarray(record.T_world_cam).reshape(-1, 4, 4))
    summary["reproduce"] = {"key": exp.key, "experiment": exp.label, "robot": robot, "config": exp.stem, "overrides": overrides}
    summary["config"] = config_dict
    d = runs_dir / exp.key
    d.mkdir(parents=True, exist_ok=True)
    arrays = record.arrays()
    write_atomic(d / "record.npz", lambda f: np.savez_compressed(f, **arrays))
    text = json.dumps(summary, indent=2, default=_json_default) + "\n"
    write_atomic(d / "summary.json", lambda f: f.write(text.encode()))
    return summary


def _finished(exp: Experiment, robot: str, runs_dir: Path) -> dict[str, Any] | None:
    """The stored summary when ``exp`` was run before with the same robot and overrides."""
    path = runs_dir / exp.key / "summary.json"
    if not path.is_file() or not (runs_dir / exp.key / "record.npz").is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    stored = summary.get("reproduce") or {}
    if stored.get("robot") != robot or stored.get("overrides") != _overrides(exp, robot):
        return None
    return summary


def _row(exp: Experiment, summary: dict[str, Any]) -> Row:
    cfg = summary.get("config") or {}
    converged = bool(summary.get("converged"))
    if exp.paper == "converges":
        as_in_paper = "yes" if converged else "no"
    elif exp.paper == "fails":
        as_in_paper = "yes" if not converged else "no"
    else:
        as_in_paper = ""
    return Row(
        key=exp.key,
        experiment=exp.label,
        figure=exp.figure,
        estimator=(cfg.get("estimator") or {}).get("name", ""),
        beta=_number((cfg.get("control") or {}).get("beta")),
        paper=exp.paper,
        status=summary.get("status", ""),
        converged=converged,
        as_in_paper=as_in_paper,
        iterations=int(summary.get("iterations", 0)),
        explorations=int(summary.get("explorations", 0)),
        position_error_mm=1e3 * _number(summary.get("final_position_error_m")),
        rotation_error_deg=_number(summary.get("final_rotation_error_deg")),
        feature_error=_number(summary.get("final_feature_error")),
        path_length_m=_number(summary.get("path_length_m")),
        max_retreat_m=_number(summary.get("max_retreat_m")),
        points_stayed_in_view=not summary.get("points_left_image", False),
        final_nu=_number(summary.get("final_jacobian_error_nu")),
        wall_time_s=_number(summary.get("wall_time_s")),
        reason=summary.get("reason", ""),
    )


def _job(exp: Experiment, robot: str, runs_dir: str, configs: str) -> dict[str, Any]:
    return run_experiment(exp, robot, Path(runs_dir), Path(configs))


def reproduce(
    out: str | Path,
    robot: str = "kinematic",
    only: Sequence[str] | None = None,
    nu: bool = True,
    workers: int = 1,
    figures: bool = True,
    stream: TextIO | None = None,
    configs: Path = CONFIGS,
) -> list[Row]:
    """Run every experiment not finished before, write the figures and the summary table; the table's rows.

    Parameters
    ----------
    out : directory of the results (``runs/``, ``figures/``, ``summary.md``, ``summary.csv``)
    robot : ``"kinematic"`` or ``"pybullet"`` (see :data:`ROBOTS`)
    only : keys of the experiments to run (default: all of :func:`experiments`)
    nu : also run F with nu recorded for every estimator of :data:`NU_ESTIMATORS`
    workers : processes running experiments side by side
    figures : write the figures (needs matplotlib)
    stream : where progress goes (default: standard error)
    """
    stream = stream or sys.stderr
    out = Path(out)
    runs_dir = out / "runs"
    todo = experiments(nu)
    if only:
        unknown = sorted(set(only) - {e.key for e in todo})
        if unknown:
            raise ConfigError(f"unknown experiment(s) {', '.join(unknown)}; expected some of {', '.join(e.key for e in todo)}")
        todo = [e for e in todo if e.key in set(only)]
    for exp in todo:  # a bad robot name fails before anything runs
        _overrides(exp, robot)
    total = len(todo)
    summaries: dict[str, dict[str, Any]] = {}
    pending = []
    t_start = time.perf_counter()
    for i, exp in enumerate(todo, 1):
        done = _finished(exp, robot, runs_dir)
        if done is not None:
            summaries[exp.key] = done
            print(f"[{i:>2}/{total}] {exp.key:<18} done before: {_outcome(done)}", file=stream, flush=True)
        else:
            pending.append(exp)
    count = total - len(pending)

    def report(exp: Experiment, summary: dict[str, Any]) -> None:
        nonlocal count
        count += 1
        summaries[exp.key] = summary
        print(f"[{count:>2}/{total}] {exp.key:<18} {_outcome(summary)}", file=stream, flush=True)

    if pending:
        print(f"running {len(pending)} of {total} experiments on the {robot} robot ({workers} worker(s))", file=stream, flush=True)
    if workers > 1 and len(pending) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_job, exp, robot, str(runs_dir), str(configs)): exp for exp in pending}
            for future in as_completed(futures):
                report(futures[future], future.result())
    else:
        for exp in pending:
            report(exp, run_experiment(exp, robot, runs_dir, configs))
    rows = [_row(exp, summaries[exp.key]) for exp in todo]
    if figures:
        written = write_figures(out, [e for e in todo], robot)
        print(f"wrote {len(written)} figure files in {out / 'figures'}", file=stream, flush=True)
    write_atomic(out / "summary.md", lambda f: f.write(markdown_summary(rows, robot).encode()))
    write_atomic(out / "summary.csv", lambda f: f.write(csv_summary(rows).encode()))
    print(f"wrote {out / 'summary.md'} and {out / 'summary.csv'} ({time.perf_counter() - t_start:.1f} s)", file=stream, flush=True)
    return rows


def _outcome(summary: dict[str, Any]) -> str:
    wall = summary.get("wall_time_s")
    return (
        f"{summary.get('status')} after {summary.get('iterations')} iterations"
        + (f" ({wall:.1f} s)" if isinstance(wall, (int, float)) else "")
    )


#: paper figure number of each experiment key, for the figure file names
_FIGURE_NUMBER = {"B": 3, "C": 4, "D": 5, "D_beta0.1": 6, "D_beta0.9": 6, "D_beta0.9_fast": 6, "E": 7, "F": 8, "F_beta0": 8, "F_beta1": 8}


def write_figures(out: str | Path, todo: Sequence[Experiment], robot: str = "kinematic") -> list[Path]:
    """The figures of the finished runs among ``todo`` into ``out/figures``; the paths written.

    ``fig<N>_<key>``: the four panels of each experiment (N: the paper's
    figure); ``fig2_tensor_elements`` from D; ``fig6_beta_comparison`` (D at
    beta 0.1 and 0.9); ``eq9_nu_estimators`` (nu on F for each estimator).
    """
    from uvservo.plotting import (
        RunData,
        image_comparison_figure,
        nu_figure,
        run_figure,
        save_figure,
        tensor_elements_figure,
    )

    out = Path(out)
    fig_dir = out / "figures"
    runs: dict[str, RunData] = {}
    for exp in todo:
        d = out / "runs" / exp.key
        if (d / "summary.json").is_file():
            runs[exp.key] = RunData.load(d, exp.label)
    where = "PyBullet, rendered images" if robot == "pybullet" else "kinematic PUMA 560, pinhole camera"
    paths: list[Path] = []
    for exp in todo:
        run = runs.get(exp.key)
        if run is None or exp.key not in _FIGURE_NUMBER:
            continue
        fig = run_figure(run, f"{exp.label} (cf. the paper's {exp.figure})\n{where}; {run.describe()}")
        paths += save_figure(fig, fig_dir, f"fig{_FIGURE_NUMBER[exp.key]}_{exp.key}")
    if "D" in runs:
        paths += save_figure(
            tensor_elements_figure(runs["D"], f"Trifocal tensor elements along the servo path of D ({where}; cf. Fig. 2)"),
            fig_dir,
            "fig2_tensor_elements",
        )
    if "D_beta0.1" in runs and "D_beta0.9" in runs:
        paths += save_figure(
            image_comparison_figure(
                [runs["D_beta0.1"], runs["D_beta0.9"]],
                ["beta = 0.1", "beta = 0.9"],
                f"Fig. 6: image trajectories of D for two values of beta ({where}; joint speed capped at 0.2 rad/s)",
            ),
            fig_dir,
            "fig6_beta_comparison",
        )
    nu_runs = [(k, r) for k, r in runs.items() if k.startswith("nu_")]
    if nu_runs:
        paths += save_figure(
            nu_figure([r for _, r in nu_runs], [k[3:] for k, _ in nu_runs],
                      f"Jacobian error nu (eq. 9) on F against the reference Jacobian ({where})"),
            fig_dir,
            "eq9_nu_estimators",
        )
    return paths


#: (column header, Row attribute, format)
_COLUMNS = (
    ("experiment", "experiment", "s"),
    ("paper", "figure", "s"),
    ("estimator", "estimator", "s"),
    ("beta", "beta", "g"),
    ("paper reports", "paper", "s"),
    ("status", "status", "s"),
    ("converged", "converged", "b"),
    ("as in paper", "as_in_paper", "s"),
    ("iterations", "iterations", "d"),
    ("exploration episodes", "explorations", "d"),
    ("position error (mm)", "position_error_mm", ".3f"),
    ("rotation error (deg)", "rotation_error_deg", ".4f"),
    ("feature error |s - s*|", "feature_error", ".2e"),
    ("camera path (m)", "path_length_m", ".3f"),
    ("max retreat (m)", "max_retreat_m", ".3f"),
    ("points stayed in view", "points_stayed_in_view", "b"),
    ("final nu", "final_nu", ".3g"),
    ("wall time (s)", "wall_time_s", ".1f"),
)


def _cell(value, spec: str) -> str:
    if spec == "b":
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "" if spec == ".3g" else "n/a"
    return f"{value:{spec}}" if spec != "s" else str(value)


def markdown_summary(rows: Sequence[Row], robot: str = "kinematic") -> str:
    """The summary table in Markdown, with the statuses against the paper's."""
    head = "| " + " | ".join(h for h, _, _ in _COLUMNS) + " |"
    rule = "|" + "|".join("---:" if spec not in ("s", "b") else "---" for _, _, spec in _COLUMNS) + "|"
    lines = [head, rule]
    for r in rows:
        cells = [_cell(getattr(r, attr), spec) for _, attr, spec in _COLUMNS]
        if not r.converged:
            cells[5] = f"**{cells[5]}**"
        lines.append("| " + " | ".join(cells) + " |")
    claimed = [r for r in rows if r.paper]
    agree = sum(r.as_in_paper == "yes" for r in claimed)
    failed = [r for r in rows if not r.converged]
    notes = "\n".join(f"- {r.key}: `{r.status}`: {r.reason}" for r in failed) or "- none"
    return (
        f"# Reproduction of the paper's experiments ({robot} robot)\n\n"
        f"{agree} of {len(claimed)} runs end as the paper reports.\n\n"
        + "\n".join(lines)
        + f"\n\nRuns that did not converge:\n\n{notes}\n"
    )


def csv_summary(rows: Sequence[Row]) -> str:
    """The summary table as CSV, one row per experiment, raw numbers (empty where not measured)."""
    buf = io.StringIO()
    fields = list(asdict(rows[0]).keys()) if rows else [f.name for f in Row.__dataclass_fields__.values()]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(r).items()})
    return buf.getvalue()


#: the table of docs/reproduction.md: the deterministic columns (no wall time)
_DOC_COLUMNS = tuple(c for c in _COLUMNS if c[1] not in ("wall_time_s", "figure"))


def doc_table(rows: Sequence[Row]) -> str:
    """The summary table without the wall time, as docs/reproduction.md shows it (the same on every run)."""
    lines = ["| " + " | ".join(h for h, _, _ in _DOC_COLUMNS) + " |",
             "|" + "|".join("---:" if spec not in ("s", "b") else "---" for _, _, spec in _DOC_COLUMNS) + "|"]
    status = [a for _, a, _ in _DOC_COLUMNS].index("status")
    for r in rows:
        cells = [_cell(getattr(r, attr), spec) for _, attr, spec in _DOC_COLUMNS]
        if not r.converged:
            cells[status] = f"**{cells[status]}**"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def doc_markers(robot: str) -> tuple[str, str]:
    return f"<!-- uvservo reproduce --robot {robot}: begin -->", f"<!-- uvservo reproduce --robot {robot}: end -->"


def update_doc(path: str | Path, robot: str, rows: Sequence[Row]) -> None:
    """Replace the table between the ``robot``'s markers in the Markdown file ``path`` with :func:`doc_table`."""
    path = Path(path)
    text = path.read_text()
    begin, end = doc_markers(robot)
    if begin not in text or end not in text:
        raise ConfigError(f"{path} has no '{begin}' ... '{end}' block to write the {robot} table into")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    path.write_text(f"{head}{begin}\n{doc_table(rows)}\n{end}{tail}")
