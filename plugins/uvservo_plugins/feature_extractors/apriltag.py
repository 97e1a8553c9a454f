"""Fiducial tags (AprilTag 36h11 by default, or any ``cv2.aruco`` dictionary): four corners per tag, stable ids.

Each tag found gives its four outer corners, the corners of its black
border, as points with ids ``4 * tag_id + corner``, ``corner`` in OpenCV's
ArUco order: 0 top-left, 1 top-right, 2 bottom-right, 3 bottom-left of the tag
as printed (clockwise in the image when the tag is seen from the front).
Points are in uvservo's pixel convention, pixel centres at +0.5 (OpenCV's
coordinates plus 0.5).

Corners are refined to sub-pixel by fitting a straight line to each side of
the black border (its edge found along the side's normal where the grey
level crosses the mean of the dark and light levels) and intersecting
neighbouring lines. A tag whose sides cannot be fitted, or whose corners
they would not fix well (its border under 1.5 px wide, a corner sharper
than 25 degrees: a tag seen steeply from the side or from far away; a side
hidden), is reported missing: the detector's own corners of such a tag can
be pixels off.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import Field, field_validator, model_validator

from uvservo.config import ComponentConfig
from uvservo.interfaces import FeatureExtractor, ImagePoints, Observation

from ..tags import DEFAULT_DICTIONARY, aruco_dictionary, corner_ids, tag_cells

__all__ = [
    "AprilTagFeatureExtractor",
    "AprilTagFeatureExtractorConfig",
    "UndistortConfig",
    "refine_corners_by_lines",
    "undistort_pixels",
]

_REFINEMENT = {
    "lines": cv2.aruco.CORNER_REFINE_SUBPIX,  # the fit starts from the detector's sub-pixel corners
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "corner-subpix": cv2.aruco.CORNER_REFINE_NONE,
    "none": cv2.aruco.CORNER_REFINE_NONE,
}
_SAMPLES = 12  # edge points per side
_OFFSETS = np.linspace(-1.0, 1.0, 13)  # along the normal, in units of the profile's half-width
_ALONG = np.linspace(0.12, 0.88, _SAMPLES)  # a cell away from the corners, where the other side's edge is
_NEXT, _PREV = [1, 2, 3, 0], [3, 0, 1, 2]  # a tag's next and previous corner (or side)
_MIN_CELL_PX = 1.5  # a narrower border is not fitted: its tag is reported missing
# nor a tag with a corner sharper than this (seen steeply from the side): there two sides' lines meet at a
# glancing angle, and an error e across a line moves the corner by e / sin(angle), over 2.4 e
_MIN_CORNER_DEG = 25.0


class UndistortConfig(ComponentConfig):
    camera_matrix: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] = Field(
        description="calibration assumed: the camera's 3x3 intrinsic matrix K, pixels, in OpenCV's convention "
        "(pixel centres at integers, as cv2.calibrateCamera gives it)"
    )
    distortion: tuple[float, ...] = Field(
        description="calibration assumed: OpenCV's distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, "
        "s3, s4[, tx, ty]]]]): 4, 5, 8, 12 or 14 numbers"
    )

    @field_validator("distortion")
    @classmethod
    def _count(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if len(value) not in (4, 5, 8, 12, 14):
            raise ValueError(f"expected 4, 5, 8, 12 or 14 distortion coefficients (OpenCV's order), got {len(value)}")
        return value

    @field_validator("camera_matrix")
    @classmethod
    def _intrinsics(cls, value):
        K = np.asarray(value, dtype=float)
        if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0.0, 0.0, 1.0]) and K[1, 0] == 0.0):
            raise ValueError(
                f"expected an intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {value}"
            )
        return value


class AprilTagFeatureExtractorConfig(ComponentConfig):
    dictionary: str = Field(
        DEFAULT_DICTIONARY,
        description="the tag family: any cv2.aruco predefined dictionary, e.g. 'DICT_APRILTAG_36h11', 'DICT_4X4_50'",
    )
    tag_ids: tuple[int, ...] | None = Field(
        None,
        description="the target's tags: every one gives four points in this order, NaN while not seen, so the point "
        "set has a fixed size; other tags are ignored. When the observation names point ids (a simulated camera), "
        "the points are those it names of these tags. Default: the points the observation names, else every tag "
        "seen, by id",
    )
    corner_refinement: Literal["lines", "subpix", "corner-subpix", "none"] = Field(
        "lines",
        description="'lines': a line fitted to each side of the black border, corners where they meet (the most "
        "accurate: 0.06-0.09 px RMS on rendered 1000 x 1000 frames of a board and a box, benchmarks/bench_apriltag.py, "
        "about 0.2 ms a tag); 'subpix': the detector's CORNER_REFINE_SUBPIX (0.24-0.69 px RMS, pulled toward the tag's "
        "inside); 'corner-subpix': cv2.cornerSubPix on the detector's corners (0.20-0.81 px); 'none' (0.6-1.0 px)",
    )
    refinement_window_px: int = Field(
        4,
        ge=1,
        le=20,
        description="half-size of the window of 'subpix' and 'corner-subpix' (and of the start of 'lines')",
    )
    threshold_window_min_px: int = Field(
        23,
        ge=3,
        description="the smallest window of the detector's adaptive threshold, px (odd); windows of min, min + step, "
        "... up to max are each tried. The default, one window of 23 px, finds as many tags as OpenCV's 3, 13 and 23 "
        "down to tags of about 20 px a side (a few fewer of 15 px), in a third of the time; smaller windows help with "
        "uneven light",
    )
    threshold_window_max_px: int = Field(23, ge=3, description="the largest window of the adaptive threshold, px")
    threshold_window_step_px: int = Field(10, ge=1, description="step between the adaptive threshold's windows, px")
    min_tag_perimeter: float = Field(
        0.03, gt=0, lt=4, description="smallest tag perimeter searched for, as a fraction of the image's larger side"
    )
    undistort: UndistortConfig | None = Field(
        None,
        description="calibration assumed: the camera's intrinsics and lens distortion (from cv2.calibrateCamera), to "
        "remove the lens's distortion from the corners (cv2.undistortPoints with P = the camera matrix, iterated to "
        "convergence). The "
        "uncalibrated servo needs no lens model; this is for users who have one",
    )

    @field_validator("dictionary")
    @classmethod
    def _known_dictionary(cls, name: str) -> str:
        aruco_dictionary(name)  # a did-you-mean ValueError for an unknown name
        return name

    @model_validator(mode="after")
    def _consistent(self):
        if self.threshold_window_max_px < self.threshold_window_min_px:
            raise ValueError(
                f"threshold_window_max_px ({self.threshold_window_max_px}) must be >= threshold_window_min_px "
                f"({self.threshold_window_min_px})"
            )
        if self.tag_ids is not None:
            count = len(aruco_dictionary(self.dictionary).bytesList)
            bad = [t for t in self.tag_ids if not 0 <= t < count]
            if bad:
                raise ValueError(f"tag_ids {bad} are not in {self.dictionary}, whose ids are 0..{count - 1}")
            if len(set(self.tag_ids)) != len(self.tag_ids):
                raise ValueError(f"tag_ids must be distinct, got {list(self.tag_ids)}")
        return self


#: iterations of the undistortion: OpenCV's default of 5 leaves errors of pixels near the corners of a wide lens
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def undistort_pixels(xy: np.ndarray, camera_matrix: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Ideal-pinhole pixels ``(N, 2)`` of distorted pixels ``xy (N, 2)`` (OpenCV's convention, both), the camera matrix
    kept (``cv2.undistortPoints`` with ``P = camera_matrix``, iterated to convergence)."""
    src = np.asarray(xy, dtype=np.float64).reshape(-1, 1, 2)
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.asarray(distortion, dtype=np.float64)
    iterate = getattr(cv2, "undistortPointsIter", None)  # OpenCV 4; OpenCV 5's undistortPoints takes the criteria
    if iterate is not None:
        out = iterate(src, K, dist, None, K, _UNDISTORT_CRITERIA)
    else:
        out = cv2.undistortPoints(src, K, dist, None, None, K, _UNDISTORT_CRITERIA)
    return out.reshape(-1, 2)


def _bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Grey levels (float) of ``image (H, W)`` at ``xy (..., 2)``, OpenCV's coordinates, bilinear, border replicated.

    In numpy rather than cv2.remap: a few thousand samples, where remap's threads cost more than they save.
    """
    h, w = image.shape
    x = np.clip(xy[..., 0], 0.0, w - 1.0)
    y = np.clip(xy[..., 1], 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.intp), max(w - 2, 0))
    y0 = np.minimum(y.astype(np.intp), max(h - 2, 0))
    fx, fy = x - x0, y - y0
    flat = image.ravel()
    i = y0 * w + x0
    top = flat[i] * (1.0 - fx) + flat[i + 1] * fx  # uint8 times float: float
    bottom = flat[i + w] * (1.0 - fx) + flat[i + w + 1] * fx
    return top * (1.0 - fy) + bottom * fy


def _fit_lines(points: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares lines through ``points (S, M, 2)`` weighted by ``weights (S, M)``, one line per column:
    unit normals ``(M, 2)`` and offsets ``(M,)``, the line being ``normal . x = offset``."""
    w = weights / np.maximum(weights.sum(0), 1e-12)
    x, y = points[..., 0], points[..., 1]
    cx, cy = (w * x).sum(0), (w * y).sum(0)
    dx, dy = x - cx, y - cy
    sxx, syy, sxy = (w * dx * dx).sum(0), (w * dy * dy).sum(0), (w * dx * dy).sum(0)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # the direction of largest spread
    nx, ny = -np.sin(theta), np.cos(theta)
    return np.stack([nx, ny], axis=-1), nx * cx + ny * cy


def refine_corners_by_lines(
    gray: np.ndarray, quads: np.ndarray, cells: int, iterations: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Tag corners where lines fitted to the sides of the black border meet.

    Parameters
    ----------
    gray : (H, W) uint8 or float array
        The image.
    quads : (K, 4, 2) array
        Approximate corners of ``K`` tags, OpenCV's pixel coordinates (centres at integers), in order around
        each tag.
    cells : int
        Cells along a tag's side, border included (8 for AprilTag 36h11): the profile across an edge stays
        within half a cell, so it sees the border and the white beside it and no data bit. A tag whose border
        is under 1.5 px wide, or with a corner sharper than 25 degrees, is not fitted.
    iterations : int
        Passes; each samples the edges along the previous pass's sides (the second centres the profiles on
        the edges, which the first finds from corners up to a pixel or two off).

    Returns
    -------
    corners : (K, 4, 2) array
        Refined corners, OpenCV's coordinates.
    fitted : (K,) bool array
        Whether each tag was refined; the others keep ``quads``.
    """
    start = np.asarray(quads, dtype=float)
    K = len(start)
    if K == 0:
        return start.copy(), np.ones(0, dtype=bool)
    # the tags' shapes, from the given corners: side j runs from corner j to corner j + 1
    d = start[:, _NEXT] - start  # (K, 4, 2)
    d_prev = d[:, _PREV]
    turn = d_prev[..., 0] * d[..., 1] - d_prev[..., 1] * d[..., 0]  # d_{j-1} x d_j, signed, at corner j
    length = np.hypot(d[..., 0], d[..., 1])
    # the border's width across side j: a cell of the tag's height over it, the part across it of the
    # neighbouring sides j - 1 and j + 1 (a sheared tag's border is thinner across than along them)
    across = np.minimum(np.abs(turn), np.abs(turn[:, _NEXT])) / np.maximum(length, 1e-9) / cells
    sine = np.abs(turn) / np.maximum(length * length[:, _PREV], 1e-9)  # of the angle at corner j
    fitted = (across >= _MIN_CELL_PX).all(-1) & (sine >= np.sin(np.radians(_MIN_CORNER_DEG))).all(-1)
    if not fitted.any():
        return start.copy(), fitted
    todo = np.flatnonzero(fitted)
    q = start[todo]
    T = len(todo)
    # (-dy, dx) turns toward the inside of a quad whose corners turn positively (y down: counter-clockwise seen)
    inward = np.repeat(np.where(turn[todo].sum(-1) >= 0, 1.0, -1.0), 4)[:, None]
    half = np.clip(0.45 * across[todo], 1.0, 5.0).reshape(-1)  # (M,) px, M = 4 T sides, rows t * 4 + j
    image = np.ascontiguousarray(gray)  # sampled where the profiles fall, in its own type (no float copy of it)
    P = len(_OFFSETS)
    middle = np.abs(np.arange(P - 1) - (P - 2) / 2)[:, None, None]
    # the sample axes lead and the sides come last: numpy reduces fast over a leading axis
    for last in [False] * (iterations - 1) + [True]:
        a = q.reshape(-1, 2)
        ds = (q[:, _NEXT] - q).reshape(-1, 2)
        scale = inward / np.maximum(np.hypot(ds[:, 0], ds[:, 1]), 1e-9)[:, None]
        n = np.stack([-ds[:, 1], ds[:, 0]], axis=-1) * scale
        base = a + _ALONG[:, None, None] * ds  # (S, M, 2)
        step = half[:, None] * n  # (M, 2)
        profile = _bilinear(image, base + _OFFSETS[:, None, None, None] * step)  # (P, S, M)
        lo, hi = profile.min(0), profile.max(0)
        level = (lo + hi) / 2
        above = profile > level
        # from the white outside (negative offsets) into the black border: the crossing nearest the middle
        distance = np.where(above[:-1] & ~above[1:], middle, np.inf)
        k = distance.argmin(0)
        flat, cell = profile.reshape(P, -1), np.arange(k.size)
        p0 = flat[k.ravel(), cell].reshape(k.shape)
        p1 = flat[k.ravel() + 1, cell].reshape(k.shape)
        frac = (p0 - level) / np.where(p0 > p1, p0 - p1, 1.0)
        offset = (_OFFSETS[k] + frac * (_OFFSETS[1] - _OFFSETS[0])) * half  # (S, M) px
        weights = np.isfinite(distance.min(0)) & (hi - lo > 16.0)
        edge = base + offset[..., None] * n
        normal, c = _fit_lines(edge, weights.astype(float))
        if last:
            # outliers out: edge points off the line by over 4.5 median residuals (at least 0.3 px)
            residual = np.abs(edge[..., 0] * normal[:, 0] + edge[..., 1] * normal[:, 1] - c)
            ranked = np.sort(np.where(weights, residual, np.inf), axis=0)
            median = ranked[weights.sum(0) // 2, np.arange(ranked.shape[1])]
            weights = weights & (residual <= np.maximum(4.5 * np.where(np.isfinite(median), median, 0.0), 0.3))
            normal, c = _fit_lines(edge, weights.astype(float))
        # corner j is where side j - 1 meets side j
        normal, c = normal.reshape(T, 4, 2), c.reshape(T, 4)
        n1, c1 = normal[:, _PREV], c[:, _PREV]
        det = n1[..., 0] * normal[..., 1] - n1[..., 1] * normal[..., 0]
        safe = np.where(np.abs(det) > 1e-6, det, 1.0)
        x = (c1 * normal[..., 1] - n1[..., 1] * c) / safe
        y = (n1[..., 0] * c - c1 * normal[..., 0]) / safe
        corner = np.stack([x, y], -1)
        ok = (weights.sum(0) >= 4).reshape(T, 4).all(-1) & (np.abs(det) > 1e-6).all(-1)
        ok &= np.isfinite(corner).all((-1, -2))
        q = np.where(ok[:, None, None], corner, q)
    moved = np.linalg.norm(q - start[todo], axis=-1).max(-1)
    ok &= moved < 0.5 * length[todo].min(-1) / cells + 1.0
    fitted[todo] = ok
    out = start.copy()
    out[todo[ok]] = q[ok]
    return out, fitted


class AprilTagFeatureExtractor(FeatureExtractor):
    """Finds fiducial tags with ``cv2.aruco`` and returns their corners as points ``4 * tag_id + corner``.

    The expected points are the corners of ``tag_ids`` in that order, or the
    point ids the observation names (a simulated camera names its target's),
    those of ``tag_ids`` when both are given; each is NaN while its tag is
    not seen. Without either, every tag seen gives its corners, by tag id. A
    tag found twice in one image is reported missing rather than guessed. The
    image may be grey ``(H, W)`` or RGB ``(H, W, 3)``, uint8.
    """

    Config = AprilTagFeatureExtractorConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self._cells = tag_cells(c.dictionary)
        self._detector_obj: cv2.aruco.ArucoDetector | None = None  # built on first use
        self._expected = None if c.tag_ids is None else corner_ids(c.tag_ids)
        if c.undistort is not None:
            self._K = np.array(c.undistort.camera_matrix, dtype=float)
            self._dist = np.array(c.undistort.distortion, dtype=float)

    def __getstate__(self):
        # OpenCV's detector does not pickle: a copy builds its own
        state = self.__dict__.copy()
        state["_detector_obj"] = None
        return state

    def _detector(self) -> "cv2.aruco.ArucoDetector":
        detector = self._detector_obj
        if detector is None:
            c = self.config
            p = cv2.aruco.DetectorParameters()
            p.cornerRefinementMethod = _REFINEMENT[c.corner_refinement]
            p.cornerRefinementWinSize = c.refinement_window_px
            p.adaptiveThreshWinSizeMin = c.threshold_window_min_px
            p.adaptiveThreshWinSizeMax = c.threshold_window_max_px
            p.adaptiveThreshWinSizeStep = c.threshold_window_step_px
            p.minMarkerPerimeterRate = c.min_tag_perimeter
            self._detector_obj = detector = cv2.aruco.ArucoDetector(aruco_dictionary(c.dictionary), p)
        return detector

    def _gray(self, observation: Observation) -> np.ndarray:
        image = observation.image
        if image is None:
            raise ValueError(
                "the 'apriltag' extractor needs an observation with an image (a camera that takes pictures); "
                "got one without"
            )
        image = np.asarray(image)
        if image.dtype != np.uint8:
            raise ValueError(f"the 'apriltag' extractor expects a uint8 image, got dtype {image.dtype}")
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[..., 0]
        elif image.ndim == 3 and image.shape[2] == 3:
            image = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
        elif image.ndim != 2:
            raise ValueError(
                f"the 'apriltag' extractor expects a grey (H, W) or RGB (H, W, 3) image, got shape {image.shape}"
            )
        if min(image.shape) < 8:
            raise ValueError(f"the 'apriltag' extractor got an image of shape {image.shape}, too small to hold a tag")
        return np.ascontiguousarray(image)

    def detect(self, gray: np.ndarray) -> dict[int, np.ndarray]:
        """Tags found in ``gray (H, W)`` uint8: ``tag_id -> (4, 2)`` corners, uvservo's pixel convention.

        Tags found more than once are left out, and with ``corner_refinement = "lines"`` those whose sides do
        not fit.
        """
        c = self.config
        corners, ids, _ = self._detector().detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return {}
        quads = np.concatenate([np.asarray(q, dtype=float).reshape(1, 4, 2) for q in corners])
        keep = np.ones(len(quads), dtype=bool)
        if c.corner_refinement == "lines":
            # a tag whose sides do not fit (seen nearly edge-on, a few pixels across, a side hidden) is left out:
            # the detector's corners of such a tag can be pixels off
            quads, keep = refine_corners_by_lines(gray, quads, self._cells)
        elif c.corner_refinement == "corner-subpix":
            w = c.refinement_window_px
            flat = quads.reshape(-1, 1, 2).astype(np.float32)
            criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
            quads = cv2.cornerSubPix(gray, flat, (w, w), (-1, -1), criteria).reshape(-1, 4, 2).astype(float)
        if c.undistort is not None:
            quads = undistort_pixels(quads.reshape(-1, 2), self._K, self._dist).reshape(-1, 4, 2)
        ids = ids.ravel().astype(int)
        unique, counts = np.unique(ids, return_counts=True)
        once = set(unique[counts == 1].tolist())
        # OpenCV's pixel centres are at integers, ours at +0.5
        return {int(t): q + 0.5 for t, q, k in zip(ids, quads, keep) if k and int(t) in once}

    def extract(self, observation: Observation) -> ImagePoints:
        found = self.detect(self._gray(observation))
        expected = self._expected
        if observation.ids is not None:
            named = np.asarray(observation.ids, dtype=int).reshape(-1)
            # the points the observation names, of the configured tags only
            expected = named if expected is None else named[np.isin(named, expected)]
        elif expected is None:
            expected = corner_ids(sorted(found))
        xy = np.full((len(expected), 2), np.nan)
        for row, pid in enumerate(expected):
            quad = found.get(int(pid) // 4)
            if quad is not None:
                xy[row] = quad[int(pid) % 4]
        return ImagePoints(xy=xy, ids=expected)
