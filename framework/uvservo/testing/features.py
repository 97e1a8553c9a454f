"""Checks of projective features: the goal, continuity along a path, lost points."""

from __future__ import annotations

import numpy as np

from uvservo.errors import LostFeaturesError, ServoFault
from uvservo.geometry.synthetic import synthetic_views
from uvservo.math.projection import project_points
from uvservo.math.transforms import euler_xyz_deg, make_transform

from ._subject import build as _build
from ._subject import fail as _fail

__all__ = ["check_feature_goal", "check_feature_continuity", "check_feature_lost_points"]


def _feature_at(feature, views, T) -> np.ndarray:
    pts = project_points(views["K"], T, views["X"])
    return feature.compute(views["initial"], pts, views["desired"])


def check_feature_goal(kind: str, cls) -> None:
    """``start`` gives a finite s_desired; s of the current view has its shape and
    equals s_desired when the current view is the desired one."""
    v = synthetic_views()
    f = _build(cls)
    s_d = np.asarray(f.start(v["initial"], v["desired"], v["auxiliary"]))
    if s_d.ndim != 1 or s_d.size == 0 or not np.all(np.isfinite(s_d)):
        _fail(cls, f"start() must return a finite (M,) vector, got {s_d!r}")
    s = np.asarray(f.compute(v["initial"], v["current"], v["desired"]))
    if s.shape != s_d.shape or not np.all(np.isfinite(s)):
        _fail(cls, f"compute() returned shape {s.shape} (expected {s_d.shape}) or non-finite values")
    if np.linalg.norm(s - s_d) < 1e-9 * max(1.0, np.linalg.norm(s_d)):
        _fail(cls, "the current view gives the same features as the desired view")
    # approach the goal: s must tend to s_desired
    errors = []
    for a in (0.9, 0.99, 0.999):
        T = make_transform(euler_xyz_deg([-10 * a, 8 * a, 25 * a]), np.array([0.06, -0.04, 0.12]) * a)
        errors.append(np.linalg.norm(_feature_at(f, v, T) - s_d))
    if not (errors[2] < errors[1] < errors[0]) or errors[2] > 0.05 * np.linalg.norm(s - s_d):
        _fail(cls, f"s does not approach s_desired as the camera approaches the goal: errors {errors}")


def check_feature_continuity(kind: str, cls) -> None:
    """A small camera motion changes s a little (no jumps of scale or sign)."""
    v = synthetic_views()
    f = _build(cls)
    s_d = f.start(v["initial"], v["desired"], v["auxiliary"])
    prev = None
    worst = 0.0
    for t in np.linspace(0.0, 1.0, 41)[:-1]:
        T = make_transform(euler_xyz_deg([-10 * t, 8 * t, 25 * t]), np.array([0.06, -0.04, 0.12]) * t)
        s = _feature_at(f, v, T)
        if prev is not None:
            worst = max(worst, np.linalg.norm(s - prev))
        prev = s
    span = np.linalg.norm(_feature_at(f, v, np.eye(4)) - s_d)
    if worst > 0.25 * span:
        _fail(cls, f"s jumps by {worst:.3g} between neighbouring views (start-to-goal distance {span:.3g})")


def check_feature_lost_points(kind: str, cls) -> None:
    """Missing points are a LostFeaturesError (or a DegenerateGeometryError), never garbage."""
    v = synthetic_views()
    f = _build(cls)
    f.start(v["initial"], v["desired"], v["auxiliary"])
    current = np.full_like(v["current"], np.nan)
    try:
        s = f.compute(v["initial"], current, v["desired"])
    except (LostFeaturesError, ServoFault):
        return
    _fail(cls, f"returned {s!r} for a view where every point is missing")


