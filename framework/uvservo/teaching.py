"""The teaching file: teach once at the goal, servo to it from anywhere, in later processes.

A teaching is a directory of two files (``docs/hardware.md`` gives every field):

- ``teaching.json``, the manifest: ``format`` (``"uvservo-teaching"``) and
  ``version`` (:data:`VERSION`); ``uvservo_version``; ``config``, the resolved
  config it was taught with; ``taught``, the part of it that changes what was
  taught (the robot, camera, extractor and feature with their parameters,
  the estimator's name, the run settings of teaching), and ``taught_hash``,
  its SHA-256; ``settings``, the loop's settings resolved from the image
  noise measured at the goal; ``noise``; ``timing``, the camera's latency
  measured at the goal (``latency_frames``, ``latency_s``, ``frame_period_s``;
  null for a camera without timestamps), which a servo run of the teaching
  uses; ``arrays``, the shape, unit and meaning of every array;
- ``teaching.npz``, the arrays of :class:`uvservo.servo.GoalRecording`: the
  goal's joints, view and point ids, the auxiliary views, the exploratory
  samples about the goal (joints and views), and every joint reading and
  capture of the goal's teaching in order, from which a servo run rebuilds
  ``s_desired``, ``J_desired`` and the projective frame with its own initial
  view (:mod:`uvservo.servo.taught`).

:func:`load_teaching` checks the format and version, and, given the config
it is used with, refuses a teaching whose taught part differs, naming every
key that does. Where the robot stands (``robot.q_start_rad``) and the
camera's timing (``freeze_after_frames``, ``latency_frames``,
``drop_fraction``) are not taught, nor are the control law, the estimator's
parameters and the loop's own run settings: those may change between
servo runs of one teaching.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uvservo.errors import ConfigError
from uvservo.output import OutputDir
from uvservo.record import json_dumps
from uvservo.servo.noise import Settings
from uvservo.servo.taught import GoalRecording

__all__ = [
    "FORMAT",
    "VERSION",
    "TAUGHT_RUN_KEYS",
    "NOT_TAUGHT",
    "LoadedTeaching",
    "TeachingMismatchError",
    "save_teaching",
    "load_teaching",
    "taught_part",
    "check_teaching",
]

FORMAT = "uvservo-teaching"
#: the version this uvservo writes and reads
VERSION = 1
MANIFEST, ARRAYS = "teaching.json", "teaching.npz"

#: run settings that change what teaching measures or resolves
TAUGHT_RUN_KEYS = (
    "seed", "noise_frames", "noise_dither_pairs", "noise_dither_rad", "exploration_step_rad", "exploration",
    "exploration_frames", "teach_frames", "teach_baseline_rad", "whiten_features", "tolerance_px", "settle_steps",
)
#: component parameters that say where the robot stands or how frames arrive, not what was taught
NOT_TAUGHT = {
    "robot": ("q_start_rad",),
    "camera": ("fps", "freeze_after_frames", "latency_frames", "drop_fraction"),
}
#: the roles whose components (name and parameters) are taught; the estimator's name alone is
_TAUGHT_ROLES = ("robot", "camera", "extractor", "feature")

#: array name -> (unit, meaning), in the manifest
_ARRAYS = {
    "q_desired": ("rad", "(n,) the joints where the goal was shown"),
    "joint_limits": ("rad", "(n, 2) the robot's lower and upper joint limits"),
    "ids": ("", "(N,) the point ids, the order of every view"),
    "points_desired": ("px", "(N, 2) the goal view: the robust mean of its frames"),
    "auxiliary": ("px", "(A, N, 2) the auxiliary views about the goal"),
    "sample_q": ("rad", "(K, n) the joints of the exploratory samples about the goal"),
    "sample_points": ("px", "(K, N, 2) their views (frames averaged)"),
    "q_reads": ("rad", "(R, n) every joint reading of the goal's teaching, in order"),
    "captures": ("px", "(C, N, 2) every capture of the goal's teaching, in order; NaN where a point was missing"),
    "lost": ("", "(C,) bool, captures of an exploratory motion with a point out of view (retried at half the step)"),
}


class TeachingMismatchError(ConfigError):
    """A teaching used with a config whose taught part differs; the message names every key that does."""


@dataclass(frozen=True)
class LoadedTeaching:
    """A teaching read back: the recording, the resolved config it was taught with, and the manifest."""

    recording: GoalRecording
    config: dict[str, Any]
    manifest: dict[str, Any]


def taught_part(config: dict[str, Any]) -> dict[str, Any]:
    """The part of a resolved config (:meth:`uvservo.Pipeline.resolved_config`) that changes what was taught."""
    out: dict[str, Any] = {}
    for role in _TAUGHT_ROLES:
        params = dict(config.get(role) or {})
        for key in NOT_TAUGHT.get(role, ()):
            params.pop(key, None)
        out[role] = params
    out["estimator"] = {"name": (config.get("estimator") or {}).get("name")}
    run = config.get("run") or {}
    out["run"] = {key: run.get(key) for key in TAUGHT_RUN_KEYS}
    return json.loads(json_dumps(out))


def _hash(part: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(part, sort_keys=True).encode()).hexdigest()


def save_teaching(teaching: GoalRecording, directory: str | Path | OutputDir, config: dict[str, Any],
                  overwrite: bool = False) -> Path:
    """Write ``teaching`` into ``directory`` (``teaching.json`` and ``teaching.npz``), all or nothing.

    Parameters
    ----------
    teaching : GoalRecording
        What :meth:`uvservo.Servo.record_goal` recorded.
    directory : path or OutputDir
        A new or empty directory (or one to replace with ``overwrite``); an
        :class:`~uvservo.output.OutputDir` is written into and committed.
    config : dict
        The resolved config it was taught with (:meth:`uvservo.Pipeline.resolved_config`).

    Raises
    ------
    ConfigError
        ``directory`` holds files and ``overwrite`` is not set.
    OutputError
        A file could not be written.
    """
    output = directory if isinstance(directory, OutputDir) else OutputDir(directory, overwrite=overwrite)
    try:
        arrays = {name: np.asarray(getattr(teaching, name)) for name in _ARRAYS}
        taught = taught_part(config)
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "uvservo_version": _version(),
            "taught_hash": _hash(taught),
            "taught": taught,
            "not_taught": {role: list(keys) for role, keys in NOT_TAUGHT.items()},
            "settings": dataclasses.asdict(teaching.settings),
            "noise": dict(teaching.noise),
            "timing": teaching.timing,
            "arrays": {name: {"shape": list(arrays[name].shape), "dtype": str(arrays[name].dtype), "unit": unit,
                              "meaning": meaning} for name, (unit, meaning) in _ARRAYS.items()},
            "config": config,
        }
        output.write(ARRAYS, lambda f: np.savez_compressed(f, **arrays))
        output.write(MANIFEST, json_dumps(manifest) + "\n")
        return output.commit()
    finally:
        if not output.committed:
            output.discard()


def _version() -> str:
    from uvservo import __version__

    return __version__


def load_teaching(directory: str | Path, config: dict[str, Any] | None = None) -> LoadedTeaching:
    """Read a teaching written by :func:`save_teaching`; with ``config``, check it fits (:func:`check_teaching`).

    Raises
    ------
    ConfigError
        Not a teaching directory, another format or version, damaged
        arrays; :class:`TeachingMismatchError` when ``config``'s taught part
        differs from the teaching's.
    """
    d = Path(directory)
    where = f"teaching {d}"
    try:
        manifest = json.loads((d / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{where}: no {MANIFEST}; give a directory written by 'uvservo teach'") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{where}: {MANIFEST} cannot be read as JSON ({err})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ConfigError(f"{where}: {MANIFEST} is not a uvservo teaching (format {got!r}, expected {FORMAT!r})")
    version = manifest.get("version")
    if version != VERSION:
        raise ConfigError(f"{where}: format version {version!r}; this uvservo reads version {VERSION} "
                          "(teach again with this uvservo)")
    try:
        with open(d / ARRAYS, "rb") as f, np.load(io.BytesIO(f.read()), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in _ARRAYS}
        settings = Settings(**manifest["settings"])
    except (OSError, KeyError, ValueError, TypeError) as err:
        raise ConfigError(f"{where}: {ARRAYS} or the settings are damaged or incomplete ({type(err).__name__}: {err})") from None
    timing = manifest.get("timing")
    if timing is not None and not isinstance(timing, dict):
        raise ConfigError(f"{where}: {MANIFEST} has timing {timing!r}; expected an object of latency_frames, latency_s "
                          "and frame_period_s, or null")
    recording = GoalRecording(settings=settings, noise=dict(manifest.get("noise") or {}), timing=timing,
                              **_checked(arrays, where))
    loaded = LoadedTeaching(recording, manifest.get("config") or {}, manifest)
    if config is not None:
        check_teaching(loaded, config)
    return loaded


def _checked(arrays: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """The arrays as the recording holds them, their shapes checked against one another."""
    n = arrays["q_desired"].shape[0] if arrays["q_desired"].ndim == 1 else -1
    N = arrays["ids"].shape[0] if arrays["ids"].ndim == 1 else -1
    expected = {"q_desired": (n,), "joint_limits": (n, 2), "ids": (N,), "points_desired": (N, 2),
                "auxiliary": (None, N, 2), "sample_q": (None, n), "sample_points": (None, N, 2),
                "q_reads": (None, n), "captures": (None, N, 2), "lost": (None,)}
    for name, shape in expected.items():
        got = arrays[name].shape
        if len(got) != len(shape) or any(e is not None and e != g for e, g in zip(shape, got)) or -1 in shape:
            raise ConfigError(f"{where}: array {name} has shape {got}, expected {tuple('K' if e is None else e for e in shape)}")
    if arrays["lost"].shape[0] != arrays["captures"].shape[0]:
        raise ConfigError(f"{where}: {arrays['lost'].shape[0]} lost flags for {arrays['captures'].shape[0]} captures")
    out = {name: np.asarray(a, dtype=float) for name, a in arrays.items()}
    out["ids"], out["lost"] = arrays["ids"].astype(int), arrays["lost"].astype(bool)
    return out


def check_teaching(teaching: LoadedTeaching, config: dict[str, Any]) -> None:
    """Raise :class:`TeachingMismatchError` naming every taught key where ``config`` differs from the teaching's."""
    ours, theirs = taught_part(config), teaching.manifest.get("taught") or {}
    if _hash(ours) == teaching.manifest.get("taught_hash") and ours == theirs:
        return
    differences = [f"{key}: taught with {a!r}, the config has {b!r}" for key, a, b in _differences(theirs, ours)]
    raise TeachingMismatchError(
        "the teaching does not fit this config; what was taught differs in " + "; ".join(differences or ["its hash"])
        + ". Teach again with this config, or use the config it was taught with"
    )


def _differences(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else key)
        return out
    return [] if a == b else [(prefix, a, b)]
