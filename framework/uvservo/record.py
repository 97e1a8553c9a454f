"""The record of one servo run: per-step data, final status and summary."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["STATUSES", "RunRecord"]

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
)


@dataclass
class RunRecord:
    """What a servo run did, step by step.

    Per-step lists (one entry per observed step ``k``): ``q (n,)``, ``s (M,)``,
    ``error = s - s_desired (M,)``, ``points (N, 2)`` pixels (NaN where
    missing), ``qdot (n,)`` the commanded velocity after that observation
    (zero on the last step), ``T_world_cam (4, 4)`` ground truth for
    evaluation only, ``step_time_s``; ``nu`` (eq. 9) when requested.
    """

    status: str = "max_iterations"
    reason: str = ""
    iterations: int = 0  # control commands sent
    q: list[np.ndarray] = field(default_factory=list)
    s: list[np.ndarray] = field(default_factory=list)
    error: list[np.ndarray] = field(default_factory=list)
    points: list[np.ndarray] = field(default_factory=list)
    qdot: list[np.ndarray] = field(default_factory=list)
    T_world_cam: list[np.ndarray] = field(default_factory=list)
    step_time_s: list[float] = field(default_factory=list)
    nu: list[float] = field(default_factory=list)
    explorations: list[int] = field(default_factory=list)
    path_t: list[float] = field(default_factory=list)
    s_desired: np.ndarray | None = None
    q_start: np.ndarray | None = None
    q_desired: np.ndarray | None = None
    points_initial: np.ndarray | None = None
    points_desired: np.ndarray | None = None
    T_world_cam_desired: np.ndarray | None = None
    target_world: np.ndarray | None = None
    config: dict[str, Any] | None = None

    # ------------------------------------------------------------ metrics
    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def final_feature_error(self) -> float:
        return float(np.linalg.norm(self.error[-1])) if self.error else float("nan")

    def _final_pose_errors(self) -> tuple[float, float]:
        from uvservo.math.transforms import pose_error

        if not self.T_world_cam or self.T_world_cam_desired is None:
            return float("nan"), float("nan")
        return pose_error(self.T_world_cam[-1], self.T_world_cam_desired)

    @property
    def final_position_error_m(self) -> float:
        return self._final_pose_errors()[0]

    @property
    def final_rotation_error_deg(self) -> float:
        return self._final_pose_errors()[1]

    @property
    def max_retreat_m(self) -> float:
        """How far the camera centre got from the target centroid beyond the
        larger of its start and goal distances (0 if never)."""
        if not self.T_world_cam or self.target_world is None or self.T_world_cam_desired is None:
            return float("nan")
        c = self.target_world.mean(axis=0)
        centres = np.array([T[:3, 3] for T in self.T_world_cam])
        d = np.linalg.norm(centres - c, axis=1)
        bound = max(d[0], float(np.linalg.norm(self.T_world_cam_desired[:3, 3] - c)))
        return float(max(0.0, d.max() - bound))

    @property
    def points_left_image(self) -> bool:
        return bool(any(np.any(~np.isfinite(p)) for p in self.points))

    @property
    def mean_step_time_s(self) -> float:
        return float(np.mean(self.step_time_s)) if self.step_time_s else float("nan")

    def summary(self) -> dict[str, Any]:
        """The JSON-able summary of the run."""
        out: dict[str, Any] = {
            "converged": self.converged,
            "status": self.status,
            "reason": self.reason,
            "iterations": self.iterations,
            "final_feature_error": self.final_feature_error,
            "final_position_error_m": self.final_position_error_m,
            "final_rotation_error_deg": self.final_rotation_error_deg,
            "max_retreat_m": self.max_retreat_m,
            "points_left_image": self.points_left_image,
            "mean_step_time_s": self.mean_step_time_s,
            "explorations": len(self.explorations),
        }
        if self.nu:
            out["final_jacobian_error_nu"] = float(self.nu[-1])
        from uvservo import __version__

        out["uvservo_version"] = __version__
        out["config"] = self.config
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step data stacked into arrays (step first)."""
        out: dict[str, np.ndarray] = {}
        for name in ("q", "s", "error", "points", "qdot", "T_world_cam", "step_time_s", "nu", "explorations", "path_t"):
            values = getattr(self, name)
            if values:
                out[name] = np.asarray(values)
        for name in ("s_desired", "q_start", "q_desired", "points_initial", "points_desired", "T_world_cam_desired", "target_world"):
            value = getattr(self, name)
            if value is not None:
                out[name] = np.asarray(value)
        return out

    def save(self, directory: str | Path) -> Path:
        """Write ``summary.json`` and ``record.npz`` into ``directory``."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        (d / "summary.json").write_text(json.dumps(self.summary(), indent=2, default=_json_default) + "\n")
        np.savez_compressed(d / "record.npz", **self.arrays())
        return d


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")
