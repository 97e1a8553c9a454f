"""The figures of the studies: compare's overlaid runs, the reproduction's figures, a sweep's rates.

Figures are drawn on :func:`uvservo.plotting.new_figure` and written as PNG
and SVG through a ``write(relative_path, bytes)`` function (an
:class:`uvservo.output.OutputDir`'s, or :func:`uvservo.output.write_file`
into a directory), so that no figure is ever half written.
``runs`` are :class:`uvservo.plotting.RunData`.
"""

from __future__ import annotations

import io
import textwrap
from typing import Any, Callable, Sequence

import numpy as np

from uvservo.plotting import equal_axes_3d, new_figure, tensor_elements_figure

__all__ = [
    "relative_feature_error",
    "image_error_px",
    "save",
    "feature_error_figure",
    "image_error_figure",
    "camera_path_figure",
    "image_paths_figure",
    "compare_figures",
    "reproduction_figures",
    "success_by_roll_figure",
    "iterations_by_roll_figure",
]

Write = Callable[[str, bytes], Any]


def save(fig, write: Write, stem: str, dpi: int = 110) -> list[str]:
    """Write ``stem.png`` and ``stem.svg`` through ``write``; the relative paths."""
    paths = []
    for ext, kwargs in (("png", {"dpi": dpi}), ("svg", {})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, **kwargs)
        write(f"{stem}.{ext}", buf.getvalue())
        paths.append(f"{stem}.{ext}")
    return paths


# ---------------------------------------------------------------- pure
def relative_feature_error(error: np.ndarray) -> np.ndarray:
    """``|s_k - s*| / |s_0 - s*|`` per step, ``(K,)`` unitless, from ``error (K, M)``; comparable across features."""
    e = np.asarray(error, dtype=float)
    if e.ndim != 2 or len(e) == 0:
        return np.empty(0)
    norm = np.linalg.norm(e, axis=1)
    return norm / norm[0] if norm[0] > 0 else norm


def image_error_px(points: np.ndarray, points_desired: np.ndarray) -> np.ndarray:
    """Largest distance of a point from its desired position per step, ``(K,)`` px (NaN where a point is missing).

    Parameters
    ----------
    points : (K, N, 2) image points per step, px
    points_desired : (N, 2) desired image points, px
    """
    p, pd = np.asarray(points, dtype=float), np.asarray(points_desired, dtype=float)
    if p.ndim != 3 or len(p) == 0 or pd.shape != p.shape[1:]:
        return np.empty(0)
    return np.max(np.linalg.norm(p - pd, axis=2), axis=1)


# ---------------------------------------------------------------- compare
def _tag(run) -> str:
    status = run.summary.get("status", "")
    return run.label if status == "converged" else f"{run.label} ({status})"


def _legend_rows(n: int) -> int:
    return -(-n // 2)


def _log_lines(runs, values, title: str, ylabel: str):
    rows = _legend_rows(len(runs))
    height, width = 5.0 + 0.22 * rows, 9.0
    # margins in inches: the y label and its tick labels are never cut
    fig = new_figure(width, height, left=1.0 / width, right=0.97, bottom=(0.9 + 0.22 * rows) / height, top=1.0 - 0.75 / height)
    ax = fig.add_subplot(1, 1, 1)
    for i, (run, y) in enumerate(zip(runs, values)):
        ok = np.isfinite(y) & (y > 0)
        if ok.any():
            ax.semilogy(np.arange(len(y))[ok], y[ok], color=f"C{i % 10}", lw=1.4, label=_tag(run))
        else:
            ax.plot([], [], color=f"C{i % 10}", lw=1.4, label=f"{_tag(run)}: no steps")
    ax.set_xlabel("iteration k")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.1 - 0.5 / height), frameon=False)
    return fig


def feature_error_figure(runs, title: str = ""):
    """Relative feature error per iteration, log scale, one line per run."""
    values = [relative_feature_error(r.arrays.get("error", np.empty((0, 0)))) for r in runs]
    return _log_lines(runs, values, title or "feature error per iteration, relative to its initial value",
                      "|s - s*| / |s0 - s*| (unitless)")


def image_error_figure(runs, title: str = ""):
    """Largest image distance of a point from its goal per iteration (px), log scale, one line per run."""
    values = [image_error_px(r.arrays.get("points", np.empty((0, 0, 2))), r.arrays.get("points_desired", np.empty((0, 2))))
              for r in runs]
    return _log_lines(runs, values, title or "image error per iteration", "max point distance to its goal (px)")


def camera_path_figure(runs, title: str = ""):
    """The camera-centre paths in 3-D (world frame, metres), the start, the goal(s) and the target points."""
    rows = _legend_rows(len(runs) + 3)
    height = 7.5 + 0.22 * rows
    fig = new_figure(8.0, height, left=0.0, right=0.95, bottom=(0.3 + 0.22 * rows) / height, top=1.0 - 0.6 / height)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    pts, goals, target = [], [], None
    for i, run in enumerate(runs):
        T = run.arrays.get("true_T_world_cam")
        if T is None or len(T) == 0:
            ax.plot([], [], [], color=f"C{i % 10}", label=f"{_tag(run)}: no steps")
            continue
        c = T[:, :3, 3]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color=f"C{i % 10}", lw=1.3, label=_tag(run))
        ax.scatter(*c[-1], color=f"C{i % 10}", marker="x", s=30)
        pts.append(c)
        Td = run.arrays.get("true_T_world_cam_desired")
        if Td is not None and Td.shape == (4, 4) and not any(np.allclose(Td[:3, 3], g) for g in goals):
            goals.append(Td[:3, 3])
        tw = run.arrays.get("true_target_world")
        if target is None and tw is not None and len(tw):
            target = tw
    note = ""
    if pts:
        ax.scatter(*pts[0][0], color="k", marker="o", s=40, label="start")
        for j, g in enumerate(goals):
            ax.scatter(*g, color="k", marker="*", s=90, label="goal" if j == 0 else None)
        cams = np.vstack([*pts, *goals])
        # the target is drawn when it does not shrink the paths to a speck
        if target is not None and np.ptp(np.vstack([cams, target]), axis=0).max() < 2.0 * max(np.ptp(cams, axis=0).max(), 1e-3):
            ax.scatter(target[:, 0], target[:, 1], target[:, 2], color="tab:green", s=12, depthshade=False, label="target points")
            cams = np.vstack([cams, target])
        elif target is not None:
            note = " (target out of the box)"
        equal_axes_3d(ax, cams)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title((title or "camera centre paths (world frame); x marks where each run ended") + note, fontsize=11)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, ncol=2, loc="lower center", frameon=False)
    return fig


def image_paths_figure(runs, title: str = ""):
    """The image paths of the points, one panel per run (pixels, v down), initial and desired points marked.

    Each panel's title is the run's whole label, wrapped to the panel's width.
    """
    from uvservo.plotting import image_panel

    n = max(1, len(runs))
    cols = min(3, n)
    rows = -(-n // cols)
    titles = [textwrap.fill(_tag(run), width=44) for run in runs]
    title_lines = max((t.count("\n") + 1 for t in titles), default=1)
    panel_h = 4.6 + 0.16 * title_lines
    width, height = 4.6 * cols + 0.9, panel_h * rows + 0.9
    # margins in inches: the v axis label and the tick labels keep their room whatever the panel count
    fig = new_figure(width, height, left=0.75 / width, right=1.0 - 0.15 / width, bottom=0.45 / height,
                     top=1.0 - 0.7 / height, wspace=0.35, hspace=0.3 + 0.05 * title_lines)
    for i, run in enumerate(runs):
        ax = fig.add_subplot(rows, cols, i + 1)
        image_panel(ax, run, title=titles[i])
        ax.set_title(titles[i], fontsize=9)
    fig.suptitle(title or "image paths of the target points", fontsize=12)
    return fig


def compare_figures(runs, write: Write, subtitle: str = "") -> list[str]:
    """The four overlaid figures of ``runs`` (``feature_error``, ``image_error``, ``camera_paths``, ``image_paths``)."""
    sub = f"\n{subtitle}" if subtitle else ""
    paths = save(feature_error_figure(runs, f"feature error per iteration, relative to its initial value{sub}"), write, "feature_error")
    paths += save(image_error_figure(runs, f"image error per iteration{sub}"), write, "image_error")
    paths += save(camera_path_figure(runs, f"camera centre paths (world frame); x: where each run ended{sub}"), write, "camera_paths")
    paths += save(image_paths_figure(runs, f"image paths of the target points{sub}"), write, "image_paths")
    return paths


# ---------------------------------------------------------------- reproduce
#: paper figure number of each experiment key, for the figure file names
FIGURE_NUMBER = {"B": 3, "C": 4, "D": 5, "D_beta0.1": 6, "D_beta0.9": 6, "D_beta0.9_fast": 6, "E": 7, "F": 8, "F_beta0": 8, "F_beta1": 8}


def reproduction_figures(runs: dict[str, Any], experiments: Sequence[Any], where: str, write: Write) -> list[str]:
    """The reproduction's figures of the finished ``runs`` (key -> RunData) among ``experiments``.

    ``fig<N>_<key>``: the four panels of each experiment (N: the paper's
    figure); ``fig2_tensor_elements`` from D; ``fig6_beta_comparison`` (D at
    beta 0.1 and 0.9); ``eq9_nu_estimators`` (nu on F for each estimator).
    """
    from uvservo.plotting import image_comparison_figure, nu_figure, run_figure

    paths: list[str] = []
    for exp in experiments:
        run = runs.get(exp.key)
        if run is None or exp.key not in FIGURE_NUMBER:
            continue
        fig = run_figure(run, f"{exp.label} (cf. the paper's {exp.figure})\n{where}; {run.describe()}")
        paths += save(fig, write, f"fig{FIGURE_NUMBER[exp.key]}_{exp.key}")
    if "D" in runs:
        fig = tensor_elements_figure(runs["D"], f"Trifocal tensor elements along the servo path of D ({where}; cf. Fig. 2)")
        paths += save(fig, write, "fig2_tensor_elements")
    if "D_beta0.1" in runs and "D_beta0.9" in runs:
        fig = image_comparison_figure(
            [runs["D_beta0.1"], runs["D_beta0.9"]], ["beta = 0.1", "beta = 0.9"],
            f"Fig. 6: image trajectories of D for two values of beta ({where}; joint speed capped at 0.2 rad/s)",
        )
        paths += save(fig, write, "fig6_beta_comparison")
    nu_runs = [(k, r) for k, r in runs.items() if k.startswith("nu_")]
    if nu_runs:
        fig = nu_figure([r for _, r in nu_runs], [k[3:] for k, _ in nu_runs],
                        f"Jacobian error nu (eq. 9) on F against the reference Jacobian ({where})")
        paths += save(fig, write, "eq9_nu_estimators")
    return paths


# ---------------------------------------------------------------- sweep
def success_by_roll_figure(sweep, stats_by_bin: Callable, rows: Sequence[Any]):
    """Success rate (%) against |roll| (binned), one line per method, one panel per condition.

    ``stats_by_bin(rows, edges)`` gives (successes, reachable trials) per bin.
    """
    edges = np.asarray(sweep.spec.report.roll_bins_deg)
    centres = (edges[:-1] + edges[1:]) / 2
    n = len(sweep.conditions)
    fig = new_figure(6.5 * n + 0.5, 5.0, wspace=0.2, bottom=0.23, top=0.78)
    for c in range(n):
        ax = fig.add_subplot(1, n, c + 1)
        for i, name in enumerate(sweep.methods):
            counts = stats_by_bin([r for r in rows if r["method"] == name and r["condition"] == c], edges)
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
    criteria = textwrap.fill(f"success = {sweep.spec.criteria.describe()}", width=int(14 * (6.5 * n + 0.5)))
    fig.suptitle(f"{sweep.spec.title or sweep.path.stem}: success rate against the roll of the goal\n{criteria}", fontsize=10)
    return fig


def iterations_by_roll_figure(sweep, rows: Sequence[Any]):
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
