"""What the servo loop saw, step by step: the record any run writes.

The loop records only what a real arm and camera give it: joint angles, image
points, features, commands and timing. A simulated run adds the ground truth
it knows (poses, the target) beside it in :class:`uvservo.sim.RunRecord`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["STATUSES", "ServoRecord", "json_dumps", "write_atomic"]

#: every status a run can end with
STATUSES = (
    "converged",
    "max_iterations",
    "diverged",
    "lost_features",
    "degenerate_geometry",
    "joint_limit",
    "unreachable",
    "interrupted",
    "component_error",
    "stale_frames",
    "declined",
    "safety_limit",
)

#: per-step lists, one entry per observed step
_PER_STEP = ("t_s", "q", "s", "s_goal", "error", "points", "inliers", "qdot", "J", "step_time_s", "nu", "path_t")
#: event lists: the steps at which something happened
_EVENTS = ("explorations", "declined_explorations")
#: values fixed at teaching
_TAUGHT = ("s_desired", "q_start", "q_desired", "points_initial", "points_desired", "ids")


@dataclass(slots=True)
class ServoRecord:
    """What a servo run did, as the loop saw it.

    It holds no ground truth and cannot be given any: its fields are fixed
    (``__slots__``), so nothing the loop or a component sets on it can carry
    a pose, a scene or IK. A simulation keeps the truth in its own objects
    and merges it afterwards (:class:`uvservo.sim.RunRecord`).

    Per-step lists (one entry per observed step ``k``, all of equal length):
    ``t_s``, the loop time, s: ``k dt`` looking then moving; in continuous
    mode the observation's timestamp from the first (``k dt`` when the camera
    gives none), :attr:`timing` saying which; ``q (n,)``; ``s (M,)``; ``s_goal (M,)``,
    the goal of that step (``s_desired``, or an intermediate goal of the
    path); ``error = s - s_desired (M,)``; ``points (N, 2)`` pixels (NaN where
    missing); ``inliers (N,)`` bool, the points the feature used (visible, and
    not rejected as outliers); ``qdot (n,)`` the commanded velocity after that observation
    (zero on the last step); ``J (M, n)`` the Jacobian used, when
    ``run.record_jacobian``; ``step_time_s``; ``nu`` (eq. 9) when
    ``run.record_reference_jacobian``; ``path_t``, the image-path parameter.
    Values a step did not reach are NaN. Events: ``explorations``, the steps
    at which exploratory motions ran. Taught: ``q_start`` and ``q_desired``, the joint
    angles read where the start and the goal were shown; the points of both
    views; ``s_desired``; ``ids`` of the points. ``config``: the resolved
    configuration of the run (every component's parameters, the scenario
    and the run settings), on hardware as in simulation.
    """

    status: str = "max_iterations"
    reason: str = ""
    traceback: str = ""  # of a component_error
    iterations: int = 0  # control commands sent
    exploratory_travel_rad: float = 0.0  # joint travel spent in exploratory motions, sum of |dq|
    noise_px: float = float("nan")  # image noise measured at teaching, px
    settings: dict[str, Any] | None = None  # the loop's settings, resolved from run and the measured noise
    timing: str = "look-then-move"  # how the loop's periods were set (run.mode, and in continuous mode their source)
    t_s: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    s: list[np.ndarray] = field(default_factory=list)
    s_goal: list[np.ndarray] = field(default_factory=list)
    error: list[np.ndarray] = field(default_factory=list)
    points: list[np.ndarray] = field(default_factory=list)
    inliers: list[np.ndarray] = field(default_factory=list)
    qdot: list[np.ndarray] = field(default_factory=list)
    J: list[np.ndarray] = field(default_factory=list)
    step_time_s: list[float] = field(default_factory=list)
    nu: list[float] = field(default_factory=list)
    explorations: list[int] = field(default_factory=list)
    declined_explorations: list[int] = field(default_factory=list)  # requests past run.max_explorations
    path_t: list[float] = field(default_factory=list)
    s_desired: np.ndarray | None = None
    q_start: np.ndarray | None = None
    q_desired: np.ndarray | None = None
    points_initial: np.ndarray | None = None
    points_desired: np.ndarray | None = None
    ids: np.ndarray | None = None
    config: dict[str, Any] | None = None

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(status={self.status!r}, iterations={self.iterations}, "
            f"steps={len(self.q)}, explorations={len(self.explorations)}, reason={self.reason!r})"
        )

    # ------------------------------------------------------------ metrics
    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def final_feature_error(self) -> float:
        return float(np.linalg.norm(self.error[-1])) if self.error else float("nan")

    @property
    def final_image_error_px(self) -> float:
        """Largest distance, px, of a point from its desired position in the last view alone.

        The convergence test (and the status line) judges instead the robust
        mean of the last ``settle_steps`` views, which the reason of a
        converged run gives; with image noise the two differ by about the
        noise of one view.
        """
        if not self.points or self.points_desired is None:
            return float("nan")
        d = np.linalg.norm(self.points[-1] - self.points_desired, axis=1)
        return float(np.max(d)) if np.all(np.isfinite(d)) else float("nan")

    @property
    def points_left_image(self) -> bool:
        if not self.points:
            return False
        try:
            every = np.asarray(self.points, dtype=float)  # one test over all steps
        except ValueError:  # steps of different shapes
            return bool(any(np.any(~np.isfinite(p)) for p in self.points))
        return not bool(np.isfinite(every).all())

    @property
    def mean_step_time_s(self) -> float:
        times = np.asarray(self.step_time_s, dtype=float)
        steps = times[np.isfinite(times)]  # the last step sent no command: NaN
        return float(np.mean(steps)) if steps.size else float("nan")

    def summary(self) -> dict[str, Any]:
        """The JSON-able summary of the run."""
        out: dict[str, Any] = {
            "converged": self.converged,
            "status": self.status,
            "reason": self.reason,
            "iterations": self.iterations,
            "final_feature_error": self.final_feature_error,
            "final_image_error_px": self.final_image_error_px,
            "points_left_image": self.points_left_image,
            "mean_step_time_s": self.mean_step_time_s,
            "explorations": len(self.explorations),
            "declined_explorations": len(self.declined_explorations),
            "exploratory_travel_rad": self.exploratory_travel_rad,
            "image_noise_px": self.noise_px,
            "settings": self.settings,
            "timing": self.timing,
        }
        measured = [v for v in self.nu if np.isfinite(v)]
        if measured:
            out["final_jacobian_error_nu"] = float(measured[-1])
        if self.traceback:
            out["traceback"] = self.traceback
        from uvservo import __version__

        out["uvservo_version"] = __version__
        out["config"] = self.config
        return _finite_or_none(out)

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step data stacked into arrays (one row per observed step), the events and the taught values.

        The keys do not depend on how far the run got: a run that ended at
        teaching writes every key, per-step arrays with zero rows and taught
        values of size 0. ``J`` and ``nu`` are written when they were
        recorded (``run.record_jacobian``, ``run.record_reference_jacobian``
        in the record's config) or are not empty. ``docs/record.md`` gives
        every key's shape, unit and frame.
        """
        n, M, N = self._dims()
        row_shapes = {
            "t_s": (), "q": (n,), "s": (M,), "s_goal": (M,), "error": (M,), "points": (N, 2), "inliers": (N,),
            "qdot": (n,), "J": (M, n), "step_time_s": (), "nu": (), "path_t": (),
        }
        optional = {"J": "record_jacobian", "nu": "record_reference_jacobian"}
        run = (self.config or {}).get("run") or {}
        out: dict[str, np.ndarray] = {}
        for name in _PER_STEP:
            values = getattr(self, name)
            if name in optional and not values and not run.get(optional[name]):
                continue
            dtype = bool if name == "inliers" else float
            out[name] = np.asarray(values, dtype=dtype) if values else np.empty((0, *row_shapes[name]), dtype=dtype)
        for name in _EVENTS:
            out[name] = np.asarray(getattr(self, name), dtype=int).reshape(-1)
        taught_shapes = {"s_desired": (0,), "q_start": (0,), "q_desired": (0,), "points_initial": (0, 2), "points_desired": (0, 2), "ids": (0,)}
        for name in _TAUGHT:
            value = getattr(self, name)
            if value is not None:
                out[name] = np.asarray(value)
            else:
                out[name] = np.empty(taught_shapes[name], dtype=int if name == "ids" else float)
        return out

    def _dims(self) -> tuple[int, int, int]:
        """Joints, features and points of the run as far as it got (0 where unknown)."""
        n = next((len(v) for v in (self.q_start, self.q_desired, *self.q[:1]) if v is not None), 0)
        M = len(self.s_desired) if self.s_desired is not None else 0
        N = next((len(v) for v in (self.ids, self.points_initial, *self.points[:1]) if v is not None), 0)
        return n, M, N

    def save(self, directory: str | Path) -> Path:
        """Write ``summary.json`` and ``record.npz`` into ``directory``, each atomically."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        summary = json_dumps(self.summary()) + "\n"
        write_atomic(d / "record.npz", lambda f: np.savez_compressed(f, **self.arrays()))
        write_atomic(d / "summary.json", lambda f: f.write(summary.encode()))
        return d


def write_atomic(path: Path, write) -> None:
    """Write ``path`` through ``write(binary_file)`` into a temporary file, then rename it into place."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _finite_or_none(out: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


def json_dumps(value: Any, indent: int | None = 2) -> str:
    """``value`` as JSON text, with the numpy types a record holds.

    Arrays become (nested) lists, numpy scalars Python numbers and bools,
    tuples lists; a float that is NaN or infinite becomes ``null`` wherever
    it sits (as the summary's top-level values always did), so the text is
    strict JSON that every reader accepts.

    Parameters
    ----------
    value : JSON-able data with numpy arrays and scalars
    indent : int or None
        Spaces per level, as :func:`json.dumps`; None for one line.

    Raises
    ------
    TypeError
        A value that is none of these (the message names its type).
    """
    return json.dumps(_plain(value), indent=indent, allow_nan=False)


def _plain(value: Any) -> Any:
    """``value`` with numpy types, tuples and non-finite floats replaced by plain JSON values."""
    if isinstance(value, float):  # np.float64 included
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, (str, bool, int)):
        return value.item() if isinstance(value, np.generic) else value
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic) and isinstance(value, (np.floating, np.integer, np.bool_)):
        return _plain(value.item())
    raise TypeError(f"not JSON serializable: {type(value).__name__} (expected numbers, strings, lists, dicts or numpy arrays)")


def _json_default(obj):
    """``default`` of :func:`json.dumps` for numpy types (kept for callers that have not moved to :func:`json_dumps`)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")
