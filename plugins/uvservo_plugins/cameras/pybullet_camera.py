"""A camera that renders the PyBullet world with PyBullet's TinyRenderer.

The target points become small spheres of flat grey (the level encodes the
id, as with the ``rendered`` camera), placed in the process's shared
PyBullet world; the image is rendered from the given camera pose with the
pinhole intrinsics turned into an OpenGL projection, without lighting
effects, so ``blobs`` can find and identify the markers. By default only
the box around the markers' projections is drawn (``region``), the rest of
the image being background; the whole image when that box cannot be trusted.
With ``distortion`` set, TinyRenderer draws the ideal pinhole image on a
canvas that holds every point the lens brings into the image, and that
image is warped as the lens would warp it (``cv2.remap``, as the
``rendered`` camera does), at the supersampled resolution, before the blocks
are averaged; the markers' box is then the box of the canvas around the
markers.

A scene that carries a tag target (``scene.tags``, a
:class:`~uvservo_plugins.tags.TagTarget`, at ``scene.T_world_target``) is
shown as its textured faces instead of marker spheres
(:meth:`~uvservo_plugins._pybullet_world.World.place_tags`), on
TinyRenderer's white background, for an extractor such as ``apriltag``; the
region drawn is then the box of the faces' corners (2 px wider). Through a
lens, the supersampled canvas box is averaged down to twice the resolution
(or to 1x at an odd supersampling) before the warp, whose sampling maps are
then those of the ``rendered`` camera, whatever the supersampling.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.interfaces import Observation
from uvservo.sim import Scene

from .._pybullet_tags import target_box
from .._pybullet_world import world
from ._model import PinholeModelCamera, PinholeModelConfig, lens_warp
from .rendered import marker_levels

__all__ = ["PybulletCamera", "PybulletCameraConfig", "TAG_SUPERSAMPLING", "opengl_projection", "opengl_view"]

#: the supersampling of a tag target when the config leaves it unset: TinyRenderer does not anti-alias, and
#: an edge a degree off the image's rows moves in whole-pixel steps, so that the apriltag extractor's corners
#: are up to 0.37 px off the pinhole projection at 4x, 0.25 px at 6x and within 0.2 px at 8x; the render's
#: time grows with the square (about 45, 100 and 175 ms of CPU for a 2 x 3 board at 1 m, 1000 x 1000)
TAG_SUPERSAMPLING = 6

_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # our camera frame (x right, y down, z ahead) -> OpenGL's


def opengl_view(T_world_cam: np.ndarray) -> list[float]:
    """Column-major OpenGL view matrix of the camera at ``T_world_cam (4, 4)``."""
    return np.linalg.inv(T_world_cam @ _FLIP).flatten(order="F").tolist()


def opengl_projection(K: np.ndarray, width: int, height: int, near: float, far: float) -> list[float]:
    """Column-major OpenGL projection of pinhole ``K (3, 3)`` for a ``width x height`` image, rows from the top."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.array(
        [
            [2 * fx / width, 0.0, 1.0 - 2 * cx / width, 0.0],
            [0.0, 2 * fy / height, 2 * cy / height - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return P.flatten(order="F").tolist()


class PybulletCameraConfig(PinholeModelConfig):
    marker_radius_m: float = Field(0.01, gt=0, description="radius of the marker spheres")
    first_level: int = Field(250, ge=41, le=254, description="grey level of the marker of id 0 (the brightest)")
    level_step: int = Field(12, ge=1, description="grey-level step down between consecutive ids")
    far_m: float = Field(10.0, gt=0, description="far clipping distance")
    supersampling: int | None = Field(
        None,
        ge=1,
        le=8,
        description="render at this many times the resolution and average the blocks: TinyRenderer does not "
        "anti-alias, and its flat discs put centroids up to 0.18 px off the projection at 1x, 0.08 px at 2x "
        "(at the paper's distances; render time grows with the square). Its edges move in whole-pixel steps: "
        "a tag target's corners, found by the apriltag extractor, are up to 0.37 px off the pinhole projection "
        "at 4x, 0.25 px at 6x and within 0.2-0.3 px at 8x (about 45, 100 and 175 ms of CPU a frame for a 2 x 3 "
        "board at 1 m). 'none' (the default): 1 for marker spheres, 6 for a tag target. Marker spheres through "
        "a lens take 1..4",
    )
    region: Literal["full", "markers"] = Field(
        "markers",
        description="'markers' (the default): TinyRenderer draws only the box around the projections of the markers "
        "(each marker's cube, widened by 2 px), the rest of the image is background: about 4 ms for the paper's "
        "target at 1000 x 1000, against 25 ms for the whole image; for a tag target, the box of its faces' "
        "corners, widened by 2 px, and the rest of the image white. The whole image is drawn instead when the box "
        "cannot be trusted or saves little: no marker, a marker corner behind the camera or nearer than "
        "min_depth_m, a pose or point that does not project, a box outside the image, or one over half of it. A "
        "simulator rendering choice: the markers' box is all it draws, so anything else in the world outside it "
        "does not show (the robot has no visual geometry). Its pixels are the whole image's but for "
        "TinyRenderer's rounding, which differs with the projection: about one frame in fifty has a rim pixel of "
        "a marker drawn otherwise (centroids within 0.04 px). With a distortion, the box is of the lens's canvas (the "
        "ideal image that the lens brings into view, larger than the image with barrel distortion), and only the "
        "pixels the lens brings the box to are warped. 'full': TinyRenderer draws every pixel of the image (the "
        "canvas, with a distortion; its time grows with the pixel count)",
    )


class PybulletCamera(PinholeModelCamera):
    """Renders the shared PyBullet world; the observation carries a grey image."""

    Config = PybulletCameraConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self._world = world()
        # TinyRenderer's pixel centres sit half a pixel off OpenGL's (measured: markers land
        # at +0.5 px in u and -0.5 px in v); shift the principal point to put them back
        k = self._markers_supersampling = 1 if c.supersampling is None else c.supersampling
        K = self.K.copy()
        K[:2] *= k  # the same view at k times the resolution: pixel (i, j) is the block k i.., k j..
        K[0, 2] -= 0.5
        K[1, 2] += 0.5
        self._K_rendered = K
        self._size_rendered = (c.image_width_px * k, c.image_height_px * k)
        self._projection = opengl_projection(K, *self._size_rendered, c.min_depth_m, c.far_m)

    def render(self, T_world_cam: np.ndarray, scene: Scene) -> Observation:
        c = self.config
        tags = getattr(scene, "tags", None)
        if tags is not None:
            self._world.place_tags(tags, scene.T_world_target)
            image = self._draw_tags(T_world_cam)
            return Observation(image_size=self.image_size, image=image, ids=scene.ids)
        levels = marker_levels(scene.ids, c.first_level, c.level_step, "PyBullet")
        self._world.place_markers(scene.points_world, levels, c.marker_radius_m)
        k = self._markers_supersampling
        if self._lens is not None:
            image = self._draw_distorted(T_world_cam, scene.points_world)
        else:
            image = self._draw_ideal(T_world_cam, scene.points_world)
        if k > 1:  # the mean of each k x k block: anti-aliased edges
            blocks = image.reshape(c.image_height_px, k, c.image_width_px, k).mean(axis=(1, 3))
            image = np.rint(blocks).astype(np.uint8)
        return Observation(image_size=self.image_size, image=image, ids=scene.ids)

    def _draw_tags(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The ``(height, width)`` image of the placed tag target, white background: the box of its faces'
        corners (of the lens's canvas, with a distortion) drawn at the supersampled resolution and averaged."""
        c = self.config
        k = TAG_SUPERSAMPLING if c.supersampling is None else c.supersampling
        outline = self._world.tag_outline_world()
        width, height = c.image_width_px, c.image_height_px
        if self._lens is None:
            box = None if c.region == "full" else target_box(self.K, T_world_cam, outline, (width, height), c.min_depth_m, 2)
            x0, y0, x1, y1 = (0, 0, width, height) if box is None else box
            image = np.full((height, width), 255, dtype=np.uint8)
            image[y0:y1, x0:x1] = _block_mean(self._draw_box(T_world_cam, k, (x0, y0, x1, y1)), k)
            return image
        # the canvas at twice the resolution keeps the edges sharp through the warp's interpolation
        canvas_scale = 2 if k % 2 == 0 else 1
        warp = lens_warp(self.K, self._lens, width, height, canvas_scale=canvas_scale)
        cx0, cy0, cx1, cy1 = warp.canvas
        box = None
        if c.region != "full":
            K = self.K.copy()
            K[0, 2] -= cx0
            K[1, 2] -= cy0
            inside = target_box(K, T_world_cam, outline, (cx1 - cx0, cy1 - cy0), c.min_depth_m, 2)
            box = None if inside is None else (inside[0] + cx0, inside[1] + cy0, inside[2] + cx0, inside[3] + cy0)
        x0, y0, x1, y1 = warp.canvas if box is None else box
        canvas = np.full(warp.canvas_shape, 255, dtype=np.uint8)
        s = canvas_scale
        canvas[s * (y0 - cy0) : s * (y1 - cy0), s * (x0 - cx0) : s * (x1 - cx0)] = _block_mean(
            self._draw_box(T_world_cam, k, (x0, y0, x1, y1)), k // s
        )
        if box is None:
            return warp.apply(canvas, background=255)
        # only the pixels the lens brings the box to: the rest of the canvas is white
        seen = warp.output_box(box)
        return warp.apply(canvas, [] if seen is None else [seen], background=255)

    def _draw_box(self, T_world_cam: np.ndarray, k: int, box: tuple[int, int, int, int]) -> np.ndarray:
        """TinyRenderer's ``(k (y1 - y0), k (x1 - x0))`` grey image of the box ``(x0, y0, x1, y1)``, pixels of
        the pinhole image (or beyond it, on a lens's canvas), at ``k`` times the resolution; white background."""
        c = self.config
        x0, y0, x1, y1 = box
        K = self.K.copy()
        K[:2] *= k
        K[0, 2] -= 0.5 + k * x0  # TinyRenderer's pixel centres, as in __init__
        K[1, 2] += 0.5 - k * y0
        w, h = k * (x1 - x0), k * (y1 - y0)
        return self._draw(T_world_cam, w, h, opengl_projection(K, w, h, c.min_depth_m, c.far_m), white=True)

    def _draw_ideal(self, T_world_cam: np.ndarray, points_world: np.ndarray) -> np.ndarray:
        """The pinhole image at the supersampled resolution: the markers' box, or the whole image."""
        c = self.config
        k = self._markers_supersampling
        box = None if c.region == "full" else self._marker_box(T_world_cam, points_world)
        if box is None:
            image = self._draw(T_world_cam, *self._size_rendered, self._projection)
        else:
            image = np.zeros((c.image_height_px * k, c.image_width_px * k), dtype=np.uint8)
            x0, y0, x1, y1 = box
            K = self._K_rendered.copy()
            K[0, 2] -= k * x0
            K[1, 2] -= k * y0
            w, h = k * (x1 - x0), k * (y1 - y0)
            image[k * y0 : k * y1, k * x0 : k * x1] = self._draw(
                T_world_cam, w, h, opengl_projection(K, w, h, c.min_depth_m, c.far_m)
            )
        return image

    def _draw_distorted(self, T_world_cam: np.ndarray, points_world: np.ndarray) -> np.ndarray:
        """The lens's image at the supersampled resolution: the ideal image drawn on the warp's canvas (the
        markers' box of it, or all of it), then warped (the pixels the lens brings the box to, or all)."""
        c = self.config
        k = self._markers_supersampling
        if k > 4:
            raise ValueError(
                f"pybullet-camera: marker spheres through a lens take supersampling 1..4 (the lens's sampling maps at "
                f"{k}x would take gigabytes), got {k}; above 4 is for tag targets"
            )
        warp = lens_warp(self.K, self._lens, c.image_width_px, c.image_height_px, k)
        cx0, cy0, _, _ = warp.canvas
        box = None if c.region == "full" else self._marker_box(T_world_cam, points_world, warp.canvas)
        x0, y0, x1, y1 = warp.canvas if box is None else box
        K = self._K_rendered.copy()
        K[0, 2] -= k * x0
        K[1, 2] -= k * y0
        w, h = k * (x1 - x0), k * (y1 - y0)
        drawn = self._draw(T_world_cam, w, h, opengl_projection(K, w, h, c.min_depth_m, c.far_m))
        if box is None:
            return warp.apply(drawn)
        canvas = np.zeros(warp.canvas_shape, dtype=np.uint8)
        canvas[k * (y0 - cy0) : k * (y1 - cy0), k * (x0 - cx0) : k * (x1 - cx0)] = drawn
        # only the pixels the lens brings the box to: the rest of the canvas is background
        seen = warp.output_box(box)
        return warp.apply(canvas, [] if seen is None else [seen])

    def _draw(
        self, T_world_cam: np.ndarray, width: int, height: int, projection: list[float], white: bool = False
    ) -> np.ndarray:
        """TinyRenderer's ``height x width`` grey image, background 0 (``white``: TinyRenderer's own 255)."""
        w = self._world
        _, _, rgba, _, _ = w.p.getCameraImage(
            width,
            height,
            viewMatrix=opengl_view(T_world_cam),
            projectionMatrix=projection,
            shadow=0,
            lightAmbientCoeff=1.0,
            lightDiffuseCoeff=0.0,
            lightSpecularCoeff=0.0,
            renderer=w.p.ER_TINY_RENDERER,
            flags=w.p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=w.client,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, 0].copy()
        if white:  # a tag target's white is 255 too: the background stays as TinyRenderer clears it
            return image
        # TinyRenderer clears to white; markers are at most first_level < 255, and flat (no
        # anti-aliasing), so the background is exactly 255 where no marker is drawn
        image[image == 255] = 0
        return image

    def _marker_box(
        self, T_world_cam: np.ndarray, points_world: np.ndarray, bounds: tuple[int, int, int, int] | None = None
    ) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)``, pixels of the image, ``x1 > x0`` and ``y1 > y0``, of a box that holds every
        marker's image; None when the box cannot be trusted or saves little: render the whole image.

        ``bounds``, ``(x0, y0, x1, y1)`` pixels of the pinhole image, is the
        area drawn, the image ``(0, 0, width, height)`` by default; a lens's
        canvas (:class:`~uvservo_plugins.cameras._model.LensWarp`) reaches
        beyond it.

        Each sphere lies in its cube, and the cube's image in the box of its
        corners' projections when every corner is in front of the near plane,
        widened by 2 px for the renderer's pixel convention. None: no marker,
        a pose or point not finite, a corner behind the camera or nearer than
        ``min_depth_m`` (the cube's image is then not the box of its corners'
        projections), a projection not finite, a box that misses the image
        (empty once clipped) or covers more than half of it.
        """
        c = self.config
        points = np.asarray(points_world, dtype=float).reshape(-1, 3)
        T = np.asarray(T_world_cam, dtype=float)
        if len(points) == 0 or not (np.isfinite(points).all() and np.isfinite(T).all()):
            return None
        r = c.marker_radius_m
        R, t = T[:3, :3], T[:3, 3]
        centres = (points - t) @ R  # camera frame: x right, y down, z ahead
        corners = (centres[:, None, :] + r * _CUBE[None, :, :]).reshape(-1, 3)
        z = corners[:, 2]
        if not np.all(z > c.min_depth_m):
            return None  # a marker's cube across or behind the camera plane or the near plane
        K = self.K
        u = K[0, 0] * corners[:, 0] / z + K[0, 2]
        v = K[1, 1] * corners[:, 1] / z + K[1, 2]
        if not (np.isfinite(u).all() and np.isfinite(v).all()):
            return None
        bx0, by0, bx1, by1 = (0, 0, c.image_width_px, c.image_height_px) if bounds is None else bounds
        # clipped to the image in floating point first: the corners of a marker near the camera plane
        # project arbitrarily far out
        x0 = int(np.floor(min(max(u.min(), bx0 - 3.0), bx1 + 3.0))) - 2
        y0 = int(np.floor(min(max(v.min(), by0 - 3.0), by1 + 3.0))) - 2
        x1 = int(np.ceil(min(max(u.max(), bx0 - 3.0), bx1 + 3.0))) + 3
        y1 = int(np.ceil(min(max(v.max(), by0 - 3.0), by1 + 3.0))) + 3
        x0, y0, x1, y1 = max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1)
        if x1 <= x0 or y1 <= y0:
            return None  # the box misses the image: nothing to trust it with
        if (x1 - x0) * (y1 - y0) > 0.5 * (bx1 - bx0) * (by1 - by0):
            return None  # most of the image: no gain
        return (x0, y0, x1, y1)


def _block_mean(image: np.ndarray, k: int) -> np.ndarray:
    """The mean of each ``k x k`` block of ``image (k h, k w)`` uint8, rounded: ``(h, w)`` uint8."""
    if k == 1:
        return image
    h, w = image.shape[0] // k, image.shape[1] // k
    return np.rint(image.reshape(h, k, w, k).mean(axis=(1, 3))).astype(np.uint8)


#: corners of the cube [-1, 1]^3
_CUBE = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
