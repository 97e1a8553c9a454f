"""What the point and image cameras share: the pinhole model, the lens, the seeded noise and the clock (not a component)."""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from uvservo.interfaces import Camera
from uvservo.math.distortion import (
    check_monotonic,
    distort_pixels,
    image_corner_radius,
    radial_fold_radius,
    undistort_normalized,
    undistort_pixels,
)
from uvservo.math.projection import intrinsic_matrix
from uvservo.sim import SimulatedCamera

from ._timing import CameraTimingConfig, TimedCamera

__all__ = ["PinholeModelConfig", "OutlierConfig", "PinholeModelCamera", "LensWarp", "lens_warp"]


class PinholeModelConfig(CameraTimingConfig):
    """The pinhole model and lens of a simulated camera, and its clock and timing faults (:class:`CameraTimingConfig`)."""

    focal_length_px: float = Field(800.0, gt=0)
    image_width_px: int = Field(1000, gt=0)
    image_height_px: int = Field(1000, gt=0)
    principal_point_px: tuple[float, float] | None = Field(None, description="default: the image centre")
    min_depth_m: float = Field(1e-3, gt=0, description="points nearer than this (or behind) are not seen")
    distortion: tuple[float, float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0, 0.0),
        description="lens distortion (k1, k2, p1, p2, k3), OpenCV's radial-tangential model applied to the "
        "normalized pinhole projection (uvservo.math.distortion); all zero (the default) is the ideal pinhole. "
        "It must be one-to-one over the image: a radial model that folds back inside the image is rejected, "
        "naming the radius where it does. A typical webcam: [-0.25, 0.08, 0, 0, 0]",
    )

    @field_validator("distortion")
    @classmethod
    def _one_to_one(cls, value, info: ValidationInfo):
        d = info.data
        if not any(value) or not {"focal_length_px", "image_width_px", "image_height_px"} <= d.keys():
            return value  # a size that failed its own check has been reported already
        f, w, h = d["focal_length_px"], d["image_width_px"], d["image_height_px"]
        cx, cy = d.get("principal_point_px") or (w / 2.0, h / 2.0)
        check_monotonic(value, image_corner_radius(intrinsic_matrix(f, cx, cy), w, h), f)
        return value


class OutlierConfig(PinholeModelConfig):
    outlier_fraction: float = Field(
        0.0,
        ge=0,
        lt=1,
        description="probability that a point of a frame is replaced by a uniformly random image location "
        "(a wrong correspondence); seeded",
    )


class PinholeModelCamera(TimedCamera, SimulatedCamera, Camera):
    """``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``, image size, and a generator seeded by :meth:`reseed`.

    A simulated camera: :meth:`capture` renders the scene of the world it is attached to, as frame ``n`` of
    a clock at ``fps`` (stamped ``n / fps`` s, counted from the last :meth:`reseed`), with the latency,
    dropped frames and freezing of its config (:class:`~uvservo_plugins.cameras._timing.TimedCamera`; the
    defaults draw nothing and change no pixel or point).
    """

    Config = PinholeModelConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        cx, cy = c.principal_point_px or (c.image_width_px / 2.0, c.image_height_px / 2.0)
        self.K = intrinsic_matrix(c.focal_length_px, cx, cy)
        self._size = np.array([c.image_width_px, c.image_height_px], dtype=float)
        #: the lens, None for the ideal pinhole (whose arithmetic is then untouched)
        self._lens = tuple(c.distortion) if any(c.distortion) else None
        self._fold_radius = radial_fold_radius(c.distortion) if self._lens is not None else np.inf
        self.reseed(0)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.config.image_width_px, self.config.image_height_px)

    def reseed(self, seed: int | None = None) -> None:
        super().reseed(seed)  # the clock restarts at frame 0, the drops are seeded on their own stream
        self._rng = np.random.default_rng(seed)
        # outliers draw from their own stream: turning them on leaves the pixel noise as it was
        self._outlier_rng = np.random.default_rng(None if seed is None else [seed, 1])

    def _distorted(self, xy: np.ndarray) -> np.ndarray:
        """Pixels ``(N, 2)`` where the lens puts the pinhole projections ``xy (N, 2)``; NaN beyond the radial
        model's fold (outside the image, where the polynomial would bring a point back into it)."""
        out = distort_pixels(xy, self.K, self._lens)
        if np.isfinite(self._fold_radius):
            K = self.K
            r2 = ((xy[:, 0] - K[0, 2]) / K[0, 0]) ** 2 + ((xy[:, 1] - K[1, 2]) / K[1, 1]) ** 2
            out[~(r2 < self._fold_radius**2)] = np.nan
        return out

    def _with_outliers(self, xy: np.ndarray) -> np.ndarray:
        """``xy (N, 2)`` with each row, with probability ``outlier_fraction``, moved to a uniformly random pixel."""
        p = getattr(self.config, "outlier_fraction", 0.0)
        if p <= 0.0:
            return xy
        rng = self._outlier_rng
        hit = rng.random(len(xy)) < p
        where = rng.random((len(xy), 2)) * self._size
        if hit.any():
            xy = xy.copy()
            xy[hit] = where[hit]
        return xy


class LensWarp:
    """How a lens warps the ideal pinhole image: the sampling maps of ``cv2.remap``.

    The distorted image is ``k`` times ``width x height`` (``k``, the scale,
    for a supersampled render). Each of its pixels is the mean of ``m x m``
    samples (``m``, the oversampling), so that a pixel integrates the light
    over its area as a sensor does: where barrel distortion shrinks the
    image, one sample per pixel aliases small markers (their centroids move
    by up to 0.07 px where two samples each way give 0.015 px). A sample
    shows the ideal image at the undistortion of its position, bilinearly
    interpolated. The ideal image is drawn on a *canvas* that holds every
    such point (with barrel distortion it reaches beyond the image): the 1x
    pixel box ``[x0, x1) x [y0, y1)`` of the ideal image, integers, drawn at
    ``c`` times that size (``c``, the canvas scale: ``k`` by default; a finer
    canvas keeps the markers' edges sharp through the interpolation).

    Attributes
    ----------
    canvas : (x0, y0, x1, y1) ints, pixels of the ideal (1x) image
    size : (k width, k height)
    map_x, map_y : (k m height, k m width) float32, read-only
        Where each sample reads the canvas, in ``cv2.remap``'s convention
        (pixel centres at integers, canvas pixels at ``c`` x).
    """

    def __init__(
        self, K: np.ndarray, distortion, width: int, height: int, scale: int = 1, oversampling: int = 1, canvas_scale: int | None = None
    ):
        k, m = int(scale), int(oversampling)
        c = k if canvas_scale is None else int(canvas_scale)
        n = k * m  # samples per 1x pixel, each way
        ii, jj = np.meshgrid((np.arange(n * width) + 0.5) / n, (np.arange(n * height) + 0.5) / n)
        u, v = _undistorted_grid(np.asarray(K, dtype=float), tuple(float(d) for d in distortion), ii, jj)
        if not (np.isfinite(u).all() and np.isfinite(v).all()):  # the config's check rules this out
            raise ValueError(f"distortion {tuple(distortion)} has no inverse at some pixels of the image")
        # two pixels of margin: bilinear sampling reads the neighbours
        x0, y0 = int(np.floor(u.min())) - 2, int(np.floor(v.min())) - 2
        x1, y1 = int(np.ceil(u.max())) + 2, int(np.ceil(v.max())) + 2
        self.scale, self.oversampling, self.canvas_scale = k, m, c
        self._K, self._distortion = np.array(K, dtype=float), tuple(float(d) for d in distortion)
        self.size = (k * width, k * height)
        self.canvas = (x0, y0, x1, y1)
        self.map_x = (c * (u - x0) - 0.5).astype(np.float32)
        self.map_y = (c * (v - y0) - 0.5).astype(np.float32)
        self.map_x.setflags(write=False)  # shared between cameras (lens_warp)
        self.map_y.setflags(write=False)

    @property
    def canvas_shape(self) -> tuple[int, int]:
        """``(rows, columns)`` of the canvas image: :attr:`canvas_scale` times the canvas box."""
        x0, y0, x1, y1 = self.canvas
        return (self.canvas_scale * (y1 - y0), self.canvas_scale * (x1 - x0))

    def output_box(self, box: tuple[float, float, float, float]) -> tuple[int, int, int, int] | None:
        """The pixels ``(x0, y0, x1, y1)``, 1x, of the distorted image that the lens's image of the ideal image's
        box ``(x0, y0, x1, y1)`` (pixels) can reach, 2 px wider each way and clipped to the image; None when
        it misses the image.

        The box of the distortion of the box's outline, sampled every half pixel or closer: the lens is
        one-to-one over the image (the config checks it), so the inside of the outline maps inside its image.
        """
        return self.output_boxes([box])[0]

    def output_boxes(self, boxes) -> list[tuple[int, int, int, int] | None]:
        """:meth:`output_box` of each of ``boxes (B, 4)``, in one pass."""
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        if len(b) == 0:
            return []
        n = max(2, int(np.ceil(2 * max(float((b[:, 2] - b[:, 0]).max()), float((b[:, 3] - b[:, 1]).max())))) + 1)
        t = np.linspace(0.0, 1.0, n)
        xs = b[:, :1] + t * (b[:, 2:3] - b[:, :1])  # (B, n)
        ys = b[:, 1:2] + t * (b[:, 3:4] - b[:, 1:2])
        x0, y0, x1, y1 = (np.broadcast_to(b[:, i : i + 1], xs.shape) for i in range(4))
        outline = np.concatenate(
            [np.stack([xs, y0], -1), np.stack([xs, y1], -1), np.stack([x0, ys], -1), np.stack([x1, ys], -1)], axis=1
        )  # (B, 4 n, 2)
        uv = distort_pixels(outline.reshape(-1, 2), self._K, self._distortion).reshape(outline.shape)
        w, h = self.size[0] // self.scale, self.size[1] // self.scale
        with np.errstate(invalid="ignore"):
            lo, hi = uv.min(axis=1), uv.max(axis=1)  # (B, 2)
        out: list[tuple[int, int, int, int] | None] = []
        for (umin, vmin), (umax, vmax) in zip(lo, hi):
            if not np.isfinite([umin, vmin, umax, vmax]).all():
                out.append(None)
                continue
            bx0 = max(0, int(np.floor(min(max(umin, -3.0), w + 3.0))) - 2)
            by0 = max(0, int(np.floor(min(max(vmin, -3.0), h + 3.0))) - 2)
            bx1 = min(w, int(np.ceil(min(max(umax, -3.0), w + 3.0))) + 2)
            by1 = min(h, int(np.ceil(min(max(vmax, -3.0), h + 3.0))) + 2)
            out.append(None if bx1 <= bx0 or by1 <= by0 else (bx0, by0, bx1, by1))
        return out

    def apply(self, canvas_image: np.ndarray, boxes=None, background: int = 0) -> np.ndarray:
        """The distorted ``(k height, k width)`` uint8 image of the ideal ``canvas_image`` (uint8,
        :attr:`canvas_shape`), grey level ``background`` (0 by default, 255 for a white world) wherever the
        lens brings no pixel of the canvas.

        ``boxes``, a list of 1x pixel boxes ``(x0, y0, x1, y1)`` of the distorted image (:meth:`output_box`),
        warps those pixels only, the rest being ``background``: their pixels are those of the whole warp (each
        pixel's samples depend on nothing else), and the canvas must be ``background`` wherever the lens brings
        no box.
        """
        if canvas_image.shape[:2] != self.canvas_shape:
            raise ValueError(f"the canvas image must have shape {self.canvas_shape}, got {canvas_image.shape}")
        if boxes is None:
            return self._warp(canvas_image, self.map_x, self.map_y, background)
        out = np.full(self.size[::-1], background, dtype=np.uint8)
        k, n = self.scale, self.scale * self.oversampling
        for x0, y0, x1, y1 in boxes:
            out[k * y0 : k * y1, k * x0 : k * x1] = self._warp(
                canvas_image,
                self.map_x[n * y0 : n * y1, n * x0 : n * x1],
                self.map_y[n * y0 : n * y1, n * x0 : n * x1],
                background,
            )
        return out

    def _warp(self, canvas_image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, background: int = 0) -> np.ndarray:
        samples = cv2.remap(
            canvas_image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=int(background)
        )
        if self.oversampling == 1:
            return samples
        m = self.oversampling
        # an integer factor: INTER_AREA is the mean of each m x m block, rounded
        return cv2.resize(samples, (samples.shape[1] // m, samples.shape[0] // m), interpolation=cv2.INTER_AREA)


def _undistorted_grid(K: np.ndarray, distortion: tuple, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ideal pixels of the distorted pixels ``u, v`` (arrays of one shape).

    A radial lens moves a point along its radius only, by a factor of the
    distorted radius alone: that factor is solved on 200 001 radii and
    interpolated (off by less than 1e-8 px, far below the float32 maps'
    precision), which takes a fraction of the time of solving every pixel.
    """
    if distortion[2] != 0.0 or distortion[3] != 0.0:
        ideal = undistort_pixels(np.stack([u, v], axis=-1).reshape(-1, 2), K, distortion)
        return ideal[:, 0].reshape(u.shape), ideal[:, 1].reshape(u.shape)
    x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    rd = np.hypot(x, y)
    radii = np.linspace(0.0, float(rd.max()) * (1 + 1e-9), 200_001)
    solved = undistort_normalized(np.column_stack([radii, np.zeros_like(radii)]), distortion)[:, 0]
    scale = np.ones_like(radii)
    scale[1:] = solved[1:] / radii[1:]
    s = np.interp(rd, radii, scale)
    if not np.isfinite(solved).all():
        s[rd >= radii[~np.isfinite(solved)].min()] = np.nan
    return K[0, 0] * x * s + K[0, 2], K[1, 1] * y * s + K[1, 2]


@lru_cache(maxsize=2)
def _cached_warp(K: tuple[float, ...], distortion: tuple[float, ...], width: int, height: int, scale: int, oversampling: int, canvas_scale: int) -> LensWarp:
    return LensWarp(np.array(K).reshape(3, 3), distortion, width, height, scale, oversampling, canvas_scale)


def lens_warp(K: np.ndarray, distortion, width: int, height: int, scale: int = 1, canvas_scale: int | None = None) -> LensWarp:
    """The :class:`LensWarp` of a camera: two samples per pixel each way in all (``scale`` of the render times
    the oversampling), shared by the cameras of the same lens and image (its maps take a second or two to
    compute at 1000 x 1000, and a pipeline is rebuilt for every run of a sweep)."""
    oversampling = max(1, -(-2 // int(scale)))
    key = tuple(np.asarray(K, dtype=float).ravel().tolist())
    canvas_scale = int(scale) if canvas_scale is None else int(canvas_scale)
    return _cached_warp(key, tuple(float(d) for d in distortion), int(width), int(height), int(scale), oversampling, canvas_scale)
