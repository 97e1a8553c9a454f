"""A run as written to disk, read back for figures; the pure functions the figures use.

:meth:`RunData.load` reads ``record.npz`` and ``summary.json`` and checks
them: a missing, unreadable, truncated or damaged file, a summary that is not
a JSON object, a value the figures need of the wrong type, or an array of the
wrong number of dimensions is a :class:`~uvservo.errors.ConfigError` naming
the file and what was expected. Per-step arrays of different lengths are
drawn up to the shortest, with a warning naming them.
"""

from __future__ import annotations

import json
import math
import warnings
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uvservo.errors import ConfigError

__all__ = ["RunData", "PER_STEP", "camera_frustum", "feature_mse", "path_length_m"]

#: per-step arrays of a record (one row per observed step), truth included
PER_STEP = ("t_s", "q", "s", "s_goal", "error", "points", "inliers", "qdot", "J", "step_time_s", "nu", "path_t",
            "true_T_world_cam")
#: number of dimensions of every array the figures read, and how docs/record.md writes its shape
_NDIM = {
    "t_s": (1, "(K,)"), "q": (2, "(K, n)"), "s": (2, "(K, M)"), "s_goal": (2, "(K, M)"), "error": (2, "(K, M)"),
    "points": (3, "(K, N, 2)"), "inliers": (2, "(K, N)"), "qdot": (2, "(K, n)"), "J": (3, "(K, M, n)"),
    "step_time_s": (1, "(K,)"), "nu": (1, "(K,)"), "path_t": (1, "(K,)"), "true_T_world_cam": (3, "(K, 4, 4)"),
    "explorations": (1, "(E,)"), "s_desired": (1, "(M,)"), "q_start": (1, "(n,)"), "q_desired": (1, "(n,)"),
    "points_initial": (2, "(N, 2)"), "points_desired": (2, "(N, 2)"), "ids": (1, "(N,)"),
    "true_target_world": (2, "(P, 3)"),
}
#: trailing dimensions fixed by the format
_TRAILING = {"points": (2,), "true_T_world_cam": (4, 4), "points_initial": (2,), "points_desired": (2,),
             "true_target_world": (3,)}
_WRITTEN_BY = "the one 'uvservo run --out DIR' writes"


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except PermissionError:
        raise ConfigError(f"'{path}' cannot be read (permission denied); expected a readable {what}") from None
    except IsADirectoryError:
        raise ConfigError(f"'{path}' is a directory; expected a file: {what}") from None
    except OSError as err:
        raise ConfigError(f"'{path}' cannot be read ({err.strerror or err}); expected {what}") from None


def _read_arrays(npz: Path) -> dict[str, np.ndarray]:
    import io

    what = f"record.npz, {_WRITTEN_BY}"
    raw = _read_bytes(npz, what)
    if not raw:
        raise ConfigError(f"'{npz}' is empty; expected {what}")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise ValueError("it holds one array, not an archive of named arrays")
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError, RuntimeError, TypeError) as err:
        raise ConfigError(
            f"'{npz}' is not a readable record (truncated or damaged: {type(err).__name__}: {err}); expected {what}"
        ) from None
    except AttributeError:  # np.load of a .npy returns a plain array, which is no context manager
        raise ConfigError(f"'{npz}' holds one array, not an archive of named arrays; expected {what}") from None
    for key, value in arrays.items():
        expected = _NDIM.get(key)
        if value.dtype.kind not in "biuf":
            raise ConfigError(f"'{npz}': '{key}' holds {value.dtype} values; expected numbers ({what})")
        if expected is None:
            continue
        ndim, shape = expected
        trailing = _TRAILING.get(key, ())
        if value.ndim != ndim or (value.size and trailing and value.shape[ndim - len(trailing):] != trailing):
            raise ConfigError(f"'{npz}': '{key}' has shape {value.shape}; expected {shape} ({what})")
    return arrays


def _read_summary(js: Path) -> dict[str, Any]:
    what = f"summary.json, {_WRITTEN_BY}"
    if not js.exists():
        return {}
    raw = _read_bytes(js, what)
    try:
        summary = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ConfigError(f"'{js}' is not UTF-8 text (byte {err.start}); expected {what}") from None
    except (json.JSONDecodeError, RecursionError) as err:
        raise ConfigError(f"'{js}' is not valid JSON ({err}); expected {what}") from None
    if not isinstance(summary, dict):
        raise ConfigError(f"'{js}' holds a JSON {type(summary).__name__}; expected a JSON object ({what})")
    for key in ("config", "settings"):
        if summary.get(key) is not None and not isinstance(summary[key], dict):
            raise ConfigError(f"'{js}': '{key}' is a {type(summary[key]).__name__}; expected an object ({what})")
    config = summary.get("config") or {}
    for table, value in config.items():
        if table in ("camera", "feature", "estimator", "control") and not isinstance(value, dict):
            raise ConfigError(f"'{js}': 'config.{table}' is a {type(value).__name__}; expected an object ({what})")
    camera = config.get("camera") or {}
    for key, low in (("focal_length_px", 0.0), ("image_width_px", 1.0), ("image_height_px", 1.0)):
        if key in camera and not _number(camera[key], low):
            raise ConfigError(f"'{js}': 'config.camera.{key}' is {camera[key]!r}; expected a finite number > {low:g}")
    pp = camera.get("principal_point_px")
    if pp is not None and not (isinstance(pp, list) and len(pp) == 2 and all(_number(v) for v in pp)):
        raise ConfigError(f"'{js}': 'config.camera.principal_point_px' is {pp!r}; expected two finite numbers")
    for table, key in (("feature", "name"), ("estimator", "name")):
        value = (config.get(table) or {}).get(key)
        if value is not None and not isinstance(value, str):
            raise ConfigError(f"'{js}': 'config.{table}.{key}' is {value!r}; expected a string")
    beta = (config.get("control") or {}).get("beta")
    if beta is not None and not _number(beta):
        raise ConfigError(f"'{js}': 'config.control.beta' is {beta!r}; expected a finite number")
    for key in ("status", "reason"):
        if summary.get(key) is not None and not isinstance(summary[key], str):
            raise ConfigError(f"'{js}': '{key}' is {summary[key]!r}; expected a string")
    return summary


def _number(value, low: float | None = None) -> bool:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return ok and (low is None or value > low)


def _aligned(arrays: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """The per-step arrays cut to the shortest, with a warning naming them when their lengths differ."""
    lengths = {k: len(arrays[k]) for k in PER_STEP if k in arrays and arrays[k].ndim}
    if len(set(lengths.values())) <= 1:
        return arrays
    shortest = min(lengths.values())
    listed = ", ".join(f"{k} {n}" for k, n in lengths.items())
    warnings.warn(
        f"{where}: the per-step arrays differ in length ({listed}); the figures draw the first {shortest} steps",
        RuntimeWarning,
        stacklevel=3,
    )
    return {k: (v[:shortest] if k in lengths else v) for k, v in arrays.items()}


@dataclass
class RunData:
    """One run as written to disk: ``arrays`` of ``record.npz``, ``summary`` of ``summary.json``.

    ``label`` names the run in titles and legends.
    """

    arrays: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)
    label: str = ""

    @classmethod
    def load(cls, directory: str | Path, label: str | None = None) -> "RunData":
        """Read and check ``directory/record.npz`` and ``directory/summary.json`` (optional).

        Raises
        ------
        ConfigError
            A file is missing, unreadable, truncated or not what ``uvservo run
            --out`` writes; the message names the file and what was expected.
        """
        d = Path(directory)
        npz, js = d / "record.npz", d / "summary.json"
        if not d.is_dir():
            raise ConfigError(f"'{d}' is not a directory; expected a directory written by 'uvservo run --out DIR'")
        if not npz.exists():
            raise ConfigError(f"'{d}' holds no record.npz: expected a directory written by 'uvservo run --out {d}'")
        arrays = _aligned(_read_arrays(npz), str(npz))
        return cls(arrays, _read_summary(js), label if label is not None else d.name)

    @classmethod
    def from_record(cls, record, label: str = "") -> "RunData":
        """From a record in memory (:class:`uvservo.record.ServoRecord` or :class:`uvservo.sim.RunRecord`)."""
        return cls(record.arrays(), record.summary(), label)

    # ------------------------------------------------------------ what the figures need
    @property
    def steps(self) -> int:
        return int(len(self.arrays.get("q", ())))

    @property
    def config(self) -> dict[str, Any]:
        config = self.summary.get("config")
        return config if isinstance(config, dict) else {}

    def table(self, name: str) -> dict[str, Any]:
        """The config's table ``name`` (``camera``, ``feature``, ...), empty when absent."""
        value = self.config.get(name)
        return value if isinstance(value, dict) else {}

    @property
    def has_truth(self) -> bool:
        T = self.arrays.get("true_T_world_cam")
        return T is not None and T.ndim == 3 and len(T) > 0 and bool(np.isfinite(T).all(axis=(1, 2)).any())

    def camera_model(self) -> tuple[np.ndarray, tuple[int, int]]:
        """``K (3, 3)`` and ``(width, height)`` px of the camera, from the config (800 px, 1000 x 1000 if absent)."""
        cam = self.table("camera")
        f = float(cam.get("focal_length_px", 800.0))
        w, h = int(cam.get("image_width_px", 1000)), int(cam.get("image_height_px", 1000))
        cx, cy = cam.get("principal_point_px") or (w / 2.0, h / 2.0)
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]]), (w, h)

    def describe(self) -> str:
        """What the config varies (feature, estimator, beta) and how the run ended."""
        control = self.table("control")
        parts = [p for p in (
            self.table("feature").get("name"),
            self.table("estimator").get("name"),
            f"beta = {control['beta']:g}" if isinstance(control.get("beta"), (int, float)) else None,
        ) if p]
        status = self.summary.get("status")
        outcome = f"{status}, {self.summary.get('iterations', self.steps)} iterations" if status else ""
        return ": ".join(p for p in (", ".join(parts), outcome) if p)

    def title(self) -> str:
        """The label, then :meth:`describe`."""
        return " - ".join(p for p in (self.label or "run", self.describe()) if p)


# ---------------------------------------------------------------- pure functions
def camera_frustum(T_world_cam: np.ndarray, K: np.ndarray, image_size: tuple[int, int], depth_m: float) -> np.ndarray:
    """The five corners of a camera's viewing pyramid in the world, ``(5, 3)`` metres.

    Row 0 is the centre; rows 1-4 the image corners (top-left, top-right,
    bottom-right, bottom-left, pixel order) back-projected to ``depth_m``
    along the optical axis.
    """
    w, h = image_size
    corners = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
    rays = (np.linalg.inv(K) @ corners.T).T * depth_m
    cam = np.vstack([np.zeros(3), rays])
    return cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


def feature_mse(error: np.ndarray) -> np.ndarray:
    """Mean square of ``error (K, M)`` per step, ``(K,)``: ``mean_i (s_i - s*_i)^2`` (NaN rows stay NaN)."""
    e = np.asarray(error, dtype=float)
    if e.ndim != 2 or e.shape[1] == 0:
        return np.full(len(e), np.nan)
    return np.mean(e**2, axis=1)


def path_length_m(T_world_cam: np.ndarray) -> float:
    """Length of the camera centre's path, metres, from poses ``(K, 4, 4)``."""
    T = np.asarray(T_world_cam, dtype=float)
    if len(T) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)))
