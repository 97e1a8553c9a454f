"""One config on many goals: the jobs of the random-goal studies (part of :mod:`uvservo.study`).

``examples/random_goals.py`` and ``benchmarks/noise_goals.py`` run a config
on goals drawn by :func:`uvservo.math.goals.sample_goals`. Each goal's job is
the config with its ``--set`` overrides and its ``[scenario]`` table replaced
by the goal (the table's other keys are not kept; ``points_m`` is given
apart); the rows come from :func:`uvservo.study.run_all`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from uvservo.config import apply_overrides, read_toml
from uvservo.study.core import Job

__all__ = ["goal_scenario", "goal_jobs", "first_step_points_left"]


#: the ``[scenario]`` keys a goal gives; the config's others (the target, the mount) are kept
_MOTION = ("rotation_deg", "translation_m", "pivot", "points_m")


def goal_scenario(rotation_deg: Sequence[float], translation_m: Sequence[float], pivot: str | None = None,
                  points_m: Any = None) -> dict[str, Any]:
    """The ``[scenario]`` table of one goal.

    Parameters
    ----------
    rotation_deg : (3,) array_like
        scipy ``'xyz'`` Euler angles of the goal, degrees.
    translation_m : (3,) array_like
        Goal translation in the initial camera frame, metres.
    pivot : {"camera", "target"}, optional
        Centre of the rotation; the scenario's default when None.
    points_m : (N, 3) array_like, optional
        Target points in the initial camera frame, metres; the default
        target when None.
    """
    table: dict[str, Any] = {
        "rotation_deg": [float(v) for v in rotation_deg],
        "translation_m": [float(v) for v in translation_m],
    }
    if pivot is not None:
        table["pivot"] = pivot
    if points_m is not None:
        table["points_m"] = [[float(v) for v in p] for p in np.asarray(points_m, dtype=float)]
    return table


def goal_jobs(config: str | Path | dict[str, Any], overrides: Sequence[str], goals: Any, *, pivot: bool = True,
              points_m: Any = None, records: bool | tuple[str, ...] = False) -> list[Job]:
    """One job per goal of ``goals``: ``config`` with ``overrides``, its ``[scenario]`` motion replaced by the goal.

    The goal gives ``rotation_deg``, ``translation_m``, ``pivot`` and
    ``points_m``; the config's other scenario keys (``target``, ``mount``,
    ``target_params``, ``hand_offset_m``, ...) are kept.

    Parameters
    ----------
    config : path or dict
        A pipeline config file, or its mapping.
    overrides : sequence of str
        ``--set`` items applied to the config (a ``scenario.*`` item is
        replaced with the table).
    goals : uvservo.math.goals.GoalSamples
        The goals: ``rotation_deg`` and ``translation_m`` of shape ``(K, 3)``.
    pivot : bool
        Write the goals' ``pivot`` into each scenario (else the default, ``camera``).
    points_m : (N, 3) array_like, optional
        Target points of every goal, metres.
    records : bool or tuple of str
        Keep these of the record's arrays in each row.

    Returns
    -------
    list of Job
        Labelled and tagged with the goal's index (``index``).
    """
    if isinstance(config, dict):
        data, source = apply_overrides(config, list(overrides)), "config"
    else:
        data, source = apply_overrides(read_toml(Path(config)), list(overrides)), f"config '{config}'"
    # the goal replaces the motion; the set-up stays the config's (its target, mount, hand offset, fixed camera)
    setup = {k: v for k, v in dict(data.get("scenario") or {}).items() if k not in _MOTION}
    if points_m is not None:
        setup.pop("target", None)
    jobs = []
    for i in range(len(goals.rotation_deg)):
        scenario = goal_scenario(goals.rotation_deg[i], goals.translation_m[i], goals.pivot if pivot else None, points_m)
        jobs.append(Job({**data, "scenario": {**setup, **scenario}}, label=f"goal {i}", tags={"index": i}, records=records,
                        source=f"{source}, goal {i}"))
    return jobs


def first_step_points_left(points: np.ndarray) -> int | None:
    """The first step at which a point was not in the image, from the record's ``points`` ``(K, N, 2)`` px; None if none."""
    points = np.asarray(points, dtype=float)
    if points.size == 0:
        return None
    left = np.flatnonzero(~np.isfinite(points.reshape(len(points), -1)).all(axis=1))
    return int(left[0]) if left.size else None
