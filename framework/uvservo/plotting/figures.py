"""The figures of servo runs, laid out like the paper's Figs. 2-8, drawn without pyplot on the Agg canvas.

Every figure function takes :class:`~uvservo.plotting.data.RunData` and
returns a :class:`matplotlib.figure.Figure`; :mod:`uvservo.plotting` lists them.
Margins are fixed (no layout engine, which would draw every figure twice) and
wide enough for every axis label; ``tests/test_plotting.py`` checks that no
label leaves its figure.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from uvservo.errors import ConfigError
from uvservo.plotting.data import RunData, camera_frustum, feature_mse

__all__ = [
    "new_figure",
    "equal_axes_3d",
    "camera_path_panel",
    "image_panel",
    "feature_error_panel",
    "joint_panel",
    "run_figure",
    "joint_velocity_figure",
    "nu_figure",
    "tensor_elements_figure",
    "image_comparison_figure",
]

_INITIAL, _DESIRED, _MIDDLE = "tab:blue", "tab:red", "black"
#: the unit of the feature MSE, by feature
_FEATURE_UNITS = {
    "trifocal": " (unitless)",
    "homography": " (unitless)",
    "image-points": " (px^2)",
}


# ---------------------------------------------------------------- panels
def equal_axes_3d(ax, points: np.ndarray) -> None:
    """Give the 3-D axes ``ax`` one scale on x, y and z, a cube 5 % larger than ``points (K, 3)`` span."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))


def new_figure(width: float, height: float, **margins):
    """A matplotlib ``Figure`` of ``width`` x ``height`` inches on an Agg canvas, with fixed margins.

    ``margins`` override ``subplots_adjust``'s left, right, bottom and top.
    Raises :class:`~uvservo.errors.ConfigError` without matplotlib.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - depends on the install
        raise ConfigError("figures need matplotlib: pip install 'uvservo[figures]'") from None
    # fixed margins: a layout engine would draw every figure twice
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(**{"left": 0.08, "right": 0.97, "bottom": 0.1, "top": 0.9, **margins})
    FigureCanvasAgg(fig)
    return fig


def _no_data(ax, text: str) -> None:
    """Say in the panel that there is nothing to draw (2-D and 3-D axes alike)."""
    # Axes3D.text takes (x, y, z, s): its 2-D text in axes coordinates is text2D
    put = getattr(ax, "text2D", ax.text)
    put(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])
    if hasattr(ax, "set_zticks"):
        ax.set_zticks([])


def _draw_frustum(ax, T: np.ndarray, K, size, depth: float, color: str, label: str) -> None:
    c = camera_frustum(T, K, size, depth)
    for i in range(1, 5):
        ax.plot(*zip(c[0], c[i]), color=color, lw=1.0)
    ring = c[[1, 2, 3, 4, 1]]
    ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=color, lw=1.0, label=label)
    # the image's top edge drawn thick shows the roll about the optical axis
    ax.plot(*zip(c[1], c[2]), color=color, lw=3.0)


def _travelled_m(T: np.ndarray) -> np.ndarray:
    """Path length of the camera centre up to each step, ``(K,)`` metres."""
    steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _halfway(T: np.ndarray) -> int:
    """The first step at which the camera has travelled half its path."""
    d = _travelled_m(T)
    return int(np.searchsorted(d, d[-1] / 2.0))


def camera_path_panel(ax, run: RunData, middle: bool = False) -> None:
    """3-D camera-centre path, target points, and the initial and desired frustums (world frame, metres)."""
    a = run.arrays
    if not run.has_truth:
        _no_data(ax, "no ground truth in this record\n(not a simulated run)")
        ax.set_title("camera path")
        return
    T = a["true_T_world_cam"]
    T = T[np.isfinite(T).all(axis=(1, 2))]  # has_truth: at least one finite pose
    centres = T[:, :3, 3]
    target = a.get("true_target_world", np.empty((0, 3)))
    target = target[np.isfinite(target).all(axis=1)] if target.ndim == 2 and target.shape[1:] == (3,) else np.empty((0, 3))
    Td = a.get("true_T_world_cam_desired")
    Td = Td if Td is not None and Td.shape == (4, 4) and np.isfinite(Td).all() else None
    K, size = run.camera_model()
    ref = target.mean(axis=0) if len(target) else centres[0] + T[0, :3, 2]
    depth = 0.25 * float(np.linalg.norm(ref - centres[0]))
    depth = depth if np.isfinite(depth) and depth > 0 else 0.1
    ax.plot(centres[:, 0], centres[:, 1], centres[:, 2], color="0.2", lw=1.2, marker=".", ms=2.5, label="camera centre path")
    _draw_frustum(ax, T[0], K, size, depth, _INITIAL, "initial camera")
    if Td is not None:
        _draw_frustum(ax, Td, K, size, depth, _DESIRED, "desired camera")
    if middle and len(T) > 2:
        k = _halfway(T)
        _draw_frustum(ax, T[k], K, size, depth, _MIDDLE, f"camera halfway along the path (step {k})")
    cams = np.vstack([centres, *(camera_frustum(t, K, size, depth) for t in (T[0], Td) if t is not None)])
    with_target = np.vstack([cams, target]) if len(target) else cams
    # the target is drawn when it does not shrink the cameras' path to a speck
    show_target = len(target) and np.ptp(with_target, axis=0).max() < 2.0 * np.ptp(cams, axis=0).max()
    if show_target:
        ax.scatter(target[:, 0], target[:, 1], target[:, 2], color="tab:green", s=14, depthshade=False, label="target points")
    pts = with_target if show_target else cams
    equal_axes_3d(ax, pts[np.isfinite(pts).all(axis=1)])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("camera path (world frame); thick edge = image top" + ("" if show_target else "\n(target out of the box)"), fontsize=10)
    ax.legend(fontsize=7, loc="upper left")


def image_panel(ax, run: RunData, title: str = "image trajectories") -> None:
    """Image trajectories of the points (pixels, v down), initial and desired positions marked."""
    a = run.arrays
    points = a.get("points", np.empty((0, 0, 2)))
    _, (w, h) = run.camera_model()
    ax.set_title(title)
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    if points.size == 0:
        _no_data(ax, "no image points recorded")
        return
    ids = a.get("ids", np.arange(points.shape[1]))
    if len(ids) != points.shape[1] or not np.isfinite(ids).all():
        ids = np.arange(points.shape[1])
    colours = [f"C{i % 10}" for i in range(points.shape[1])]
    for j in range(points.shape[1]):
        ax.plot(points[:, j, 0], points[:, j, 1], color=colours[j], lw=1.0, label=f"point {int(ids[j])}")
    p0 = a.get("points_initial")
    p0 = p0 if p0 is not None and len(p0) else points[0]
    pd = a.get("points_desired")
    ax.scatter(p0[:, 0], p0[:, 1], facecolors="none", edgecolors="k", s=40, label="initial", zorder=3)
    if pd is not None and len(pd):
        ax.scatter(pd[:, 0], pd[:, 1], marker="*", color="k", s=60, label="desired", zorder=3)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6.5, ncol=2, loc="best")


def _explorations(ax, run: RunData) -> None:
    ex = run.arrays.get("explorations", ())
    for i, k in enumerate(ex):
        ax.axvline(k, color="tab:orange", lw=0.7, ls=":", label="exploration" if i == 0 else None)


def feature_error_panel(ax, run: RunData) -> None:
    """Mean square of ``s - s*`` per iteration, log scale; also to the path's intermediate goal when it has one."""
    a = run.arrays
    name = (run.config.get("feature") or {}).get("name")
    ax.set_title(f"feature error: mean square of s - s* over the {name or 'feature'} elements", fontsize=10)
    ax.set_xlabel("iteration k")
    ax.set_ylabel("mean (s - s*)^2" + _FEATURE_UNITS.get(name, ""))
    err = a.get("error")
    if err is None or len(err) == 0:
        _no_data(ax, "no features recorded")
        return
    k = np.arange(len(err))
    mse = feature_mse(err)
    ax.semilogy(k, mse, color="tab:purple", lw=1.5, label="to s* (goal)")
    s, sg = a.get("s"), a.get("s_goal")
    if s is not None and sg is not None and len(sg) and np.nanmax(np.abs(sg - (s - err))) > 1e-12:
        ax.semilogy(k, feature_mse(s - sg), color="tab:gray", lw=1.0, ls="--", label="to the path's intermediate goal")
    _explorations(ax, run)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7)


def joint_panel(ax, run: RunData) -> None:
    """Joint angles (rad) per iteration, the desired ones dashed."""
    a = run.arrays
    q = a.get("q")
    ax.set_title("joint angles")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("q (rad)")
    if q is None or len(q) == 0:
        _no_data(ax, "no joint angles recorded")
        return
    qd = a.get("q_desired")
    for j in range(q.shape[1]):
        (line,) = ax.plot(np.arange(len(q)), q[:, j], lw=1.3, label=f"q{j + 1}")
        if qd is not None and len(qd) == q.shape[1] and np.isfinite(qd[j]):
            ax.axhline(qd[j], color=line.get_color(), lw=0.7, ls="--")
    ax.plot([], [], color="0.4", lw=0.7, ls="--", label="desired")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="best")


def run_figure(run: RunData, title: str | None = None):
    """The paper's Figs. 3-8 for one run: camera path, image trajectories, feature MSE, joint angles."""
    fig = new_figure(12.0, 10.5, left=0.07, right=0.97, bottom=0.06, top=0.87, wspace=0.22, hspace=0.28)
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    camera_path_panel(ax3, run)
    image_panel(fig.add_subplot(2, 2, 2), run)
    feature_error_panel(fig.add_subplot(2, 2, 3), run)
    joint_panel(fig.add_subplot(2, 2, 4), run)
    fig.suptitle(title or run.title(), fontsize=12)
    return fig


def joint_velocity_figure(run: RunData, title: str | None = None):
    """Commanded joint velocities (rad/s) per iteration."""
    fig = new_figure(8.0, 4.5, left=0.12)  # room for the tick labels (-0.025) and the y-label
    ax = fig.add_subplot(1, 1, 1)
    qdot = run.arrays.get("qdot")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("commanded qdot (rad/s)")
    ax.set_title(title or f"{run.label}: joint velocities")
    if qdot is None or len(qdot) == 0:
        _no_data(ax, "no commands recorded")
        return fig
    for j in range(qdot.shape[1]):
        ax.plot(np.arange(len(qdot)), qdot[:, j], lw=1.2, label=f"qdot{j + 1}")
    _explorations(ax, run)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    return fig


def nu_figure(runs: Sequence[RunData], labels: Sequence[str] | None = None, title: str | None = None):
    """nu = ||J_R - J||_F (eq. 9) per iteration, one panel per run, with ``||J||_F`` for scale when ``J`` was recorded.

    Linear scale: right after an exploration (dotted) the estimate is the
    measured Jacobian and nu drops to zero.
    """
    labels = list(labels) if labels is not None else [r.label for r in runs]
    recorded = [(r, lab) for r, lab in zip(runs, labels) if r.arrays.get("nu") is not None and np.isfinite(r.arrays["nu"]).any()]
    cols = min(3, max(1, len(recorded)))
    rows = max(1, -(-len(recorded) // cols))
    fig = new_figure(4.6 * cols + 1.0, 3.6 * rows + 0.8, left=0.07 if cols > 1 else 0.1, right=0.98,
                  bottom=0.1 if rows > 1 else 0.14, top=0.88 if rows > 1 else 0.82, wspace=0.18, hspace=0.4)
    fig.suptitle(title or "Jacobian estimation error against the reference Jacobian (eq. 9)", fontsize=12)
    if not recorded:
        _no_data(fig.add_subplot(1, 1, 1), "nu was not recorded (run.record_reference_jacobian = false)")
        return fig
    top = max(
        max(np.nanmax(r.arrays["nu"]), np.nanmax(np.linalg.norm(r.arrays["J"], axis=(1, 2))) if len(r.arrays.get("J", ())) else 0.0)
        for r, _ in recorded
    )
    first = None
    for i, (run, label) in enumerate(recorded):
        ax = fig.add_subplot(rows, cols, i + 1, sharey=first)
        first = first or ax
        nu = run.arrays["nu"]
        ax.plot(np.arange(len(nu)), nu, lw=1.4, color="tab:blue", label="nu = ||J_R - J||_F")
        J = run.arrays.get("J")
        if J is not None and len(J) == len(nu):
            ax.plot(np.arange(len(J)), np.linalg.norm(J, axis=(1, 2)), lw=1.0, ls="--", color="0.4", label="||J||_F (scale)")
        _explorations(ax, run)
        ax.set_ylim(0, 1.05 * top)
        ax.set_title(label)
        ax.set_xlabel("iteration k")
        if i % cols == 0:
            ax.set_ylabel("feature units / rad")
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
    return fig


def _element_names(M: int) -> list[str]:
    if M == 27:  # T[i, j, k] = T_i^{jk}, 1-based as the paper prints them
        return [f"$T_{i + 1}^{{{j + 1}{k + 1}}}$" for i in range(3) for j in range(3) for k in range(3)]
    return [f"s{m + 1}" for m in range(M)]


def tensor_elements_figure(run: RunData, title: str | None = None, labelled: int = 4):
    """Fig. 2: (a) the camera path with the initial, a middle and the desired camera; (b) every feature element
    along it, normalized by its largest absolute value over the path.

    The elements are told apart by a colour bar of their names (one colour
    per element, in order); the ``labelled`` elements that change most along
    the path are also named at the end of their lines.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm

    fig = new_figure(14.0, 6.0, left=0.03, right=0.88, bottom=0.1, top=0.88, wspace=0.15)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    camera_path_panel(ax3, run, middle=True)
    ax3.set_title("(a) camera path: initial (blue), halfway (black), desired (red)")
    ax = fig.add_subplot(1, 2, 2)
    s = run.arrays.get("s")
    ax.set_ylabel("element / max |element| (unitless)")
    ax.set_title("(b) feature elements along the path, each normalized by its max |value|")
    if s is None or len(s) == 0 or s.ndim != 2:
        _no_data(ax, "no features recorded")
    else:
        finite = np.all(np.isfinite(s), axis=1)
        T = run.arrays.get("true_T_world_cam")
        if T is not None and len(T) == len(s) and len(T):
            x = _travelled_m(T)[finite]
            ax.set_xlabel("distance travelled by the camera centre (m)")
        else:
            x = np.arange(len(s))[finite]
            ax.set_xlabel("iteration k")
        s = s[finite]
        M = s.shape[1]
        scale = np.max(np.abs(s), axis=0) if len(s) else np.zeros(M)
        normalized = np.divide(s, scale, out=np.zeros_like(s), where=scale > 0)
        names = _element_names(M)
        cmap = colormaps["turbo"].resampled(M)
        for m in range(M):
            ax.plot(x, normalized[:, m], lw=1.0, color=cmap(m))
        if len(s):
            change, placed = np.ptp(normalized, axis=0), []
            for m in np.argsort(-change, kind="stable"):
                if len(placed) == labelled:
                    break
                if any(abs(normalized[-1, m] - y) < 0.1 for y in placed):
                    continue  # a label already sits there
                placed.append(normalized[-1, m])
                ax.annotate(names[m], (x[-1], normalized[-1, m]), xytext=(4, 0), textcoords="offset points",
                            fontsize=8, color=cmap(m), va="center")
        ax.set_ylim(-1.05, 1.05)
        ax.grid(True, alpha=0.3)
        bar = fig.colorbar(ScalarMappable(norm=BoundaryNorm(np.arange(M + 1) - 0.5, M), cmap=cmap), ax=ax,
                           fraction=0.05, pad=0.06, ticks=np.arange(M))
        bar.ax.set_yticklabels(names, fontsize=7 if M <= 30 else 5)
        bar.set_label("element (one colour each)", fontsize=8)
    fig.suptitle(title or f"{run.label}: feature elements along the servo path (cf. the paper's Fig. 2)", fontsize=12)
    return fig


def image_comparison_figure(runs: Sequence[RunData], labels: Sequence[str], title: str):
    """Image trajectories of several runs side by side (Fig. 6)."""
    fig = new_figure(6.0 * len(runs), 6.0, left=0.08, right=0.97, top=0.87, wspace=0.25)
    for i, (run, label) in enumerate(zip(runs, labels)):
        image_panel(fig.add_subplot(1, len(runs), i + 1), run, title=label)
    fig.suptitle(title, fontsize=12)
    return fig


