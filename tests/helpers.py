"""Shared builders for the test suite."""

from __future__ import annotations

import importlib.metadata as md

import numpy as np

import uvservo
from uvservo import Pipeline, RunConfig

_KINDS = {  # pipeline role -> kind; any spelling works, the table name too
    "robot": "robots",
    "camera": "cameras",
    "extractor": "feature_extractors",
    "feature": "projective_features",
    "estimator": "jacobian_estimators",
    "control": "control_laws",
}


def make_pipeline(run=None, control_params=None, **parts):
    """A pipeline whose parts are registry names or component instances.

    Defaults: free-camera, pinhole, projected, image-points, broyden,
    proportional(gain=0.2, beta=0.5).
    """
    chosen = dict(robot="free-camera", camera="pinhole", extractor="projected", feature="image-points",
                  estimator="broyden", control="proportional")
    chosen.update(parts)
    built = {}
    for role, value in chosen.items():
        if isinstance(value, str):
            params = (control_params or {"gain": 0.2, "beta": 0.5}) if role == "control" else {}
            value = uvservo.make(_KINDS[role], value, **params)
        built[role] = value
    return Pipeline(**built, run=run or RunConfig(progress=False, max_iterations=300))


class CommandLog:
    """Wraps a robot and records every command it receives."""

    def __init__(self, robot):
        self.robot = robot
        self.commands = []
        original = robot.apply_velocity

        def apply_velocity(qdot, dt):
            self.commands.append(np.array(qdot, dtype=float))
            original(qdot, dt)

        robot.apply_velocity = apply_velocity


class _Dist:
    def __init__(self, name):
        self.name = name


def entry_point(name: str, value: str, group: str, dist: str) -> md.EntryPoint:
    """An entry point as a distribution named ``dist`` would register it."""
    ep = md.EntryPoint(name, value, group)
    # EntryPoint is immutable; attach a distribution the way importlib does
    object.__setattr__(ep, "dist", _Dist(dist))
    return ep


def brute_force_neighbours(memory, q_c, radius):
    """Sequence numbers of the samples of ``memory`` within ``radius`` of ``q_c``, by a scan of every one."""
    seqs, Q, _ = memory.samples()
    return seqs[np.linalg.norm(Q - q_c, axis=1) < radius]
