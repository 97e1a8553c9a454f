"""A sweep's report: its rows, the success criteria, per-method statistics, the summary page and the progress bar.

Part of :mod:`uvservo.study`. Rows are :class:`uvservo.study.core.Row` with the
trial's columns as tags; ``trials.csv`` holds :data:`ROW_FIELDS`.
"""

from __future__ import annotations

import csv
import math
import statistics
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Sequence, TextIO

import numpy as np

from uvservo.study.core import Row, finite
from uvservo.study.spec import CriteriaSpec
from uvservo.study.tables import csv_table

__all__ = [
    "ROW_FIELDS",
    "LOST",
    "SweepProgress",
    "judge",
    "trial_tags",
    "trial_row",
    "lost_row",
    "trials_csv",
    "read_trials_csv",
    "method_statistics",
    "bins",
    "markdown_summary",
]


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


def judge(row: Any, criteria: CriteriaSpec) -> str:
    """Why ``row`` is not a success (``""`` if it is): its status, or the first criterion a converged run missed."""
    if row["status"] != "converged":
        return row["status"]
    if criteria.points_in_view and row["points_left_image"]:
        return "converged, points left the image"
    if criteria.max_retreat_m is not None and not (finite(row["max_retreat_m"]) and row["max_retreat_m"] < criteria.max_retreat_m):
        return f"converged, retreat >= {criteria.max_retreat_m:g} m"
    pos = row["final_position_error_m"]
    if criteria.max_position_error_m is not None and not (finite(pos) and pos <= criteria.max_position_error_m):
        return f"converged, position error > {1e3 * criteria.max_position_error_m:g} mm"
    rot = row["final_rotation_error_deg"]
    if criteria.max_rotation_error_deg is not None and not (finite(rot) and rot <= criteria.max_rotation_error_deg):
        return f"converged, rotation error > {criteria.max_rotation_error_deg:g} deg"
    return ""


#: the status of a trial whose worker process died before its result came back (not stored: a resume runs it)
LOST = "worker_lost"


def trial_tags(trial) -> dict[str, Any]:
    """The columns of ``trials.csv`` that describe the trial itself (everything needed to re-run it)."""
    return {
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
    }


def trial_row(trial, summary: dict[str, Any], criteria: CriteriaSpec) -> Row:
    """The ``trials.csv`` row of ``trial`` from its summary (NaN where not measured), judged by ``criteria``.

    Raises
    ------
    TypeError, ValueError
        A summary whose values are not of the types a run writes.
    """
    row = Row.from_summary(summary, trial.id, trial_tags(trial))
    failure = judge(row, criteria)
    row.tags.update(failure=failure, success=failure == "")
    return row


def lost_row(trial, reason: str) -> Row:
    """The row of a trial lost with its worker: status :data:`LOST`, a failure, nothing measured."""
    summary = {"status": LOST, "converged": False, "reason": reason, "iterations": 0, "explorations": 0}
    row = Row.from_summary(summary, trial.id, trial_tags(trial))
    row.tags.update(failure=LOST, success=False)
    return row


def trials_csv(rows: Iterable[Any]) -> str:
    """The rows as CSV, columns :data:`ROW_FIELDS`; floats written exactly (``repr``), empty where not measured."""
    return csv_table(rows, ROW_FIELDS)


def read_trials_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``trials.csv``, as strings keyed by :data:`ROW_FIELDS`."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def method_statistics(rows: Sequence[Any], methods: Sequence[str], conditions: int) -> list[dict[str, Any]]:
    """Per method and condition: trials, unreachable, success, rate over reachable trials, iterations,
    exploration episodes, retreat and the failures by status (converged runs that miss a criterion by that criterion)."""
    out = []
    for c in range(conditions):
        for name in methods:
            mine = [r for r in rows if r["method"] == name and r["condition"] == c]
            reach = [r for r in mine if r["status"] != "unreachable"]
            ok = [r for r in reach if r["success"]]
            retreat = [r["max_retreat_m"] for r in reach if finite(r["max_retreat_m"])]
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


def bins(rows: Sequence[Any], edges: Sequence[float]) -> list[tuple[int, int]]:
    """(successes, reachable trials) per |roll| bin; the last bin includes its upper edge."""
    counts = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:])):
        last = i == len(edges) - 2
        inside = [r for r in rows if r["status"] != "unreachable" and lo <= abs(r["roll_deg"]) and (abs(r["roll_deg"]) <= hi if last else abs(r["roll_deg"]) < hi)]
        counts.append((sum(r["success"] for r in inside), len(inside)))
    return counts


def _f(value, spec: str = ".3f", scale: float = 1.0) -> str:
    return "n/a" if value is None else f"{value * scale:{spec}}"


def markdown_summary(sweep, rows: Sequence[Any], command: str = "", wall_time_s: float | None = None, workers: str = "") -> str:
    """The summary page: the study, the criteria, per-method statistics, success by |roll| and the failed trials."""
    spec, g = sweep.spec, sweep.goals
    sc = spec.scenarios
    total = len(sweep.trials())
    stats = method_statistics(rows, list(sweep.methods), len(sweep.conditions))
    lost = [r for r in rows if r["status"] == LOST]
    finished = [r for r in rows if r["status"] != LOST]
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
        f"- methods: {len(sweep.methods)}; trials: {total}, finished: {len(finished)}"
        + ("" if len(finished) == total else " (partial: run the same command again to finish)"),
    ]
    if lost:
        lines.append(
            f"- **lost: {len(lost)} trial(s)** whose worker process died ({', '.join(r['trial'] for r in lost[:10])}"
            + (", ..." if len(lost) > 10 else "") + f"): counted as failures `{LOST}`; running the command again runs them"
        )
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
            cells = [f"{k}/{n}" if n else "-" for k, n in bins(mine, edges)]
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
