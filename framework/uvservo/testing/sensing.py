"""Checks of cameras (capture, and a simulated camera's projection and seeding) and of feature extractors."""

from __future__ import annotations

import numpy as np

from uvservo.errors import UvservoError
from uvservo.interfaces import ImagePoints, Observation
from uvservo.sim import Scene, SimulatedCamera

from ._subject import build as _build
from ._subject import fail as _fail

__all__ = ["check_camera_capture", "check_camera_projection", "check_camera_deterministic", "check_extractor_output"]


class _FixedMount:
    """A camera mount for checks: a fixed pose and a scene."""

    def __init__(self, T_world_cam: np.ndarray, scene: Scene):
        self.T_world_cam, self.scene = T_world_cam, scene

    def camera_pose(self) -> np.ndarray:
        return self.T_world_cam


_CHECK_POINTS = np.array([[0.0, 0.0, 1.0], [0.05, -0.03, 1.2], [-0.04, 0.02, 0.9], [0.0, 0.0, -1.0]])
_CHECK_IDS = np.array([7, 3, 5, 9])


def check_camera_capture(kind: str, cls) -> None:
    """``capture()`` returns an Observation of the camera's image size: an image of (height, width), or points
    with their ids; a simulated camera, attached to a scene with points ahead, reports the points it sees."""
    cam = _build(cls)
    w, h = cam.image_size
    if not (w > 0 and h > 0):
        _fail(cls, f"image_size must be positive, got {(w, h)}")
    simulated = isinstance(cam, SimulatedCamera)
    if simulated:
        cam.reseed(0)
        cam.attach(_FixedMount(np.eye(4), Scene(_CHECK_POINTS, ids=_CHECK_IDS)))
    obs = cam.capture()
    if not isinstance(obs, Observation):
        _fail(cls, f"capture() must return an Observation, got {type(obs).__name__}")
    if obs.points is None and obs.image is None:
        _fail(cls, "capture() returned neither points nor an image")
    if obs.image is not None and np.asarray(obs.image).shape[:2] != (h, w):
        _fail(cls, f"the image has shape {np.asarray(obs.image).shape}, expected (height, width) = {(h, w)}")
    if obs.points is not None and (obs.ids is None or np.asarray(obs.points).shape != (len(obs.ids), 2)):
        _fail(cls, f"points must be (N, 2) with N ids, got {np.asarray(obs.points).shape} and {obs.ids}")
    if simulated and obs.points is not None and not np.isfinite(np.asarray(obs.points, dtype=float)).all(axis=1).any():
        _fail(
            cls,
            "capture() reported every point missing (all NaN), though three of the scene's points lie in front of "
            "the camera: a camera that promises points must report those it sees",
        )


def check_camera_projection(kind: str, cls) -> None:
    """A simulated camera: points ahead are seen with their ids; points behind are missing; pinhole rays hold."""
    cam = _build(cls)
    w, h = cam.image_size
    cam.reseed(0)
    obs = cam.render(np.eye(4), Scene(_CHECK_POINTS, ids=_CHECK_IDS))
    if not isinstance(obs, Observation):
        _fail(cls, f"render() must return an Observation, got {type(obs).__name__}")
    if obs.points is not None:
        P = np.asarray(obs.points)
        if P.shape != (4, 2) or obs.ids is None or list(obs.ids) != [7, 3, 5, 9]:
            _fail(cls, f"points must be (N, 2) with the scene's ids, got {P.shape} and {obs.ids}")
        if not np.all(np.isfinite(P[:3])):
            _fail(cls, f"points in front of the camera were reported missing: {P[:3]}")
        if np.any(np.isfinite(P[3])):
            _fail(cls, f"a point behind the camera was reported at {P[3]}")
        if np.any(P[:3] < 0) or np.any(P[:3, 0] > w) or np.any(P[:3, 1] > h):
            _fail(cls, f"visible points lie outside the image: {P[:3]}")


def check_camera_deterministic(kind: str, cls) -> None:
    """A simulated camera: the same seed gives the same observation."""
    cam = _build(cls)
    scene = Scene(np.array([[0.0, 0.0, 1.0], [0.05, -0.03, 1.2], [-0.04, 0.02, 0.9]]))
    out = []
    for _ in range(2):
        cam.reseed(123)
        obs = cam.render(np.eye(4), scene)
        out.append(obs.points if obs.points is not None else obs.image)
    if not np.array_equal(np.asarray(out[0]), np.asarray(out[1]), equal_nan=True):
        _fail(cls, "two observations after reseed(123) differ")


# ----------------------------------------------------------------- extractors


def check_extractor_output(kind: str, cls) -> None:
    """Image points with ids; missing flagged and NaN; an empty observation is a clear error."""
    ext = _build(cls)
    ext.reset()
    points = np.array([[100.0, 200.0], [np.nan, np.nan], [640.5, 480.25]])
    image = np.zeros((1000, 1000), dtype=np.uint8)
    obs = Observation(image_size=(1000, 1000), points=points, ids=np.array([4, 5, 6]), image=image)
    out = ext.extract(obs)
    if not isinstance(out, ImagePoints):
        _fail(cls, f"extract() must return ImagePoints, got {type(out).__name__}")
    if not np.array_equal(np.isnan(out.xy).any(axis=1), out.missing):
        _fail(cls, "missing points must be exactly the NaN rows")
    if not set(out.ids.tolist()) <= {4, 5, 6}:
        _fail(cls, f"returned ids {out.ids} that are not in the observation")
    try:
        ext.extract(Observation(image_size=(1000, 1000)))
    except (ValueError, UvservoError):
        pass
    else:
        _fail(cls, "accepted an observation with neither points nor image")
