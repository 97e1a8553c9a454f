"""Tag targets in PyBullet: the faces of a :class:`~uvservo_plugins.tags.TagTarget` as textured meshes (not a component).

Each face of a target is one flat mesh in the face's frame (origin at the
texture's top-left corner, x right, y down, z into the face; see
:mod:`uvservo_plugins.tags`): a front of two triangles wound
counter-clockwise as seen from -z, carrying the face's texture, and a back
of the same two triangles wound the other way, all of whose texture
coordinates fall on the texture's top-left pixel (white margin), so the
face is an opaque white sheet seen from behind. TinyRenderer culls faces
seen from behind, so the two never fight for a pixel.

Texture coordinates: TinyRenderer looks a texel up without filtering, at
``floor(u W)`` along the rows and ``floor(v H)`` up the columns of the image
flipped upside down (OpenGL's v up); a face point at texture pixel
coordinates ``(x, y)`` (pixel edges at integers, ``y`` down) therefore has
``(u, v) = (x / W, 1 - y / H)``, and the texel it shows is the one that
covers it in :mod:`uvservo_plugins.tags`' convention. Interpolation across
a triangle is perspective-correct, so one quad per face suffices.

:func:`render_world` draws the world the way the ``pybullet-camera`` does
(its :func:`~uvservo_plugins.cameras.pybullet_camera.opengl_view` and
:func:`~uvservo_plugins.cameras.pybullet_camera.opengl_projection`, and its
half-pixel shift of the principal point for TinyRenderer's pixel centres), as
a reference for tests and benchmarks.
"""

from __future__ import annotations

import difflib
from typing import Callable

import numpy as np

from uvservo.math.transforms import euler_xyz_deg, make_transform

from .tags import TagFace, TagTarget, angled_boards, box_target, tag_board

__all__ = [
    "TAG_TARGETS",
    "make_tag_target",
    "facing_pose",
    "face_mesh",
    "outline_world",
    "target_box",
    "render_world",
]

#: tag targets by name: a flat board, a box with tags on three faces, two boards hinged like a book
TAG_TARGETS: dict[str, Callable[..., TagTarget]] = {
    "tag-board": tag_board,
    "tag-box": box_target,
    "tag-angled": angled_boards,
}


def make_tag_target(name: str, **params) -> TagTarget:
    """The tag target called ``name`` in :data:`TAG_TARGETS`, built with ``params``.

    Parameters
    ----------
    name : str
        "tag-board" (:func:`~uvservo_plugins.tags.tag_board`), "tag-box"
        (:func:`~uvservo_plugins.tags.box_target`) or "tag-angled"
        (:func:`~uvservo_plugins.tags.angled_boards`).
    **params
        That builder's keyword arguments (``rows``, ``cols``, ``tag_size_m``, ``faces``, ``fold_deg``, ...).

    Raises
    ------
    ValueError
        ``name`` is not a tag target (the message suggests the closest), or a parameter is not the builder's.
    """
    builder = TAG_TARGETS.get(name)
    if builder is None:
        close = difflib.get_close_matches(str(name), TAG_TARGETS, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"Unknown tag target {name!r}.{hint} Available: {', '.join(TAG_TARGETS)}.")
    try:
        return builder(**params)
    except TypeError as exc:
        raise ValueError(f"tag target {name!r} ({builder.__name__}) got parameters it does not take: {exc}") from None


def facing_pose(target: TagTarget, distance_m: float, rotation_deg=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``T_cam_target (4, 4)``: the target seen by a camera, its points' centroid ``distance_m`` straight ahead.

    With ``rotation_deg`` zero the target's frame has the camera's orientation, so a flat board is seen
    upright from the front; ``rotation_deg`` (scipy ``'xyz'`` Euler angles, degrees) turns the target about
    its centroid, e.g. ``(45, 35, 0)`` to show a box's front, right and top faces about equally (each at 59 degrees
    from its normal).
    """
    if not distance_m > 0:
        raise ValueError(f"distance_m must be > 0 metres, got {distance_m}")
    R = euler_xyz_deg(rotation_deg)
    centroid = target.points.mean(axis=0)
    return make_transform(R, np.array([0.0, 0.0, float(distance_m)]) - R @ centroid)


def face_mesh(face: TagFace) -> dict[str, list]:
    """The face as a PyBullet mesh in its own frame: ``createVisualShape(GEOM_MESH, **face_mesh(face))``.

    Returns
    -------
    dict
        ``vertices`` (8, 3) metres, ``indices`` (12,), ``uvs`` (8, 2) and ``normals`` (8, 3), as lists: the front
        (four corners, normal -z, the texture over the whole face) and the back (the same corners, normal +z,
        every texture coordinate inside the top-left texel).
    """
    w, h = face.size_m
    height, width = face.texture.shape[:2]
    corners = [[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]]
    front_uv = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]
    inside = [0.5 / width, 1.0 - 0.5 / height]  # the centre of the top-left texel
    # seen from -z with y down, the corners in this order turn clockwise on the page and
    # counter-clockwise in OpenGL's y-up image: front facing
    front = [0, 2, 1, 0, 3, 2]
    back = [4, 5, 6, 4, 6, 7]
    return {
        "vertices": corners + corners,
        "indices": front + back,
        "uvs": front_uv + [inside] * 4,
        "normals": [[0.0, 0.0, -1.0]] * 4 + [[0.0, 0.0, 1.0]] * 4,
    }


def outline_world(target: TagTarget, T_world_target: np.ndarray) -> np.ndarray:
    """``(4 F, 3)`` the corners of every face of ``target`` placed at ``T_world_target (4, 4)``, metres."""
    T = np.asarray(T_world_target, dtype=float)
    parts = []
    for face in target.faces:
        T_world_face = T @ face.T_target_face
        parts.append(face.outline_face @ T_world_face[:3, :3].T + T_world_face[:3, 3])
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def target_box(
    K: np.ndarray,
    T_world_cam: np.ndarray,
    points_world: np.ndarray,
    image_size: tuple[int, int],
    min_depth_m: float = 1e-3,
    margin_px: int = 2,
) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` pixels, the box of the image that holds the projections of ``points_world (N, 3)``.

    The faces are flat and convex, so their images lie in the box of their corners' projections when
    every corner is in front of the camera; the box is widened by ``margin_px`` (for TinyRenderer's pixel
    rounding) and clipped to the image. None when the box cannot be trusted (no point, a point not finite
    or nearer than ``min_depth_m``) or misses the image: draw the whole image then.
    """
    points = np.asarray(points_world, dtype=float).reshape(-1, 3)
    T = np.asarray(T_world_cam, dtype=float)
    if len(points) == 0 or not (np.isfinite(points).all() and np.isfinite(T).all()):
        return None
    cam = (points - T[:3, 3]) @ T[:3, :3]
    if not np.all(cam[:, 2] > min_depth_m):
        return None
    u = K[0, 0] * cam[:, 0] / cam[:, 2] + K[0, 1] * cam[:, 1] / cam[:, 2] + K[0, 2]
    v = K[1, 1] * cam[:, 1] / cam[:, 2] + K[1, 2]
    width, height = int(image_size[0]), int(image_size[1])
    x0 = max(0, int(np.floor(max(u.min(), -1.0))) - margin_px)
    y0 = max(0, int(np.floor(max(v.min(), -1.0))) - margin_px)
    x1 = min(width, int(np.ceil(min(u.max(), width + 1.0))) + margin_px)
    y1 = min(height, int(np.ceil(min(v.max(), height + 1.0))) + margin_px)
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1, y1)


def render_world(
    world,
    K: np.ndarray,
    T_world_cam: np.ndarray,
    image_size: tuple[int, int],
    supersampling: int = 1,
    box: tuple[int, int, int, int] | None = None,
    near_m: float = 1e-3,
    far_m: float = 10.0,
    background: int = 255,
) -> np.ndarray:
    """A grey image of the PyBullet ``world`` through the pinhole ``K (3, 3)`` at ``T_world_cam (4, 4)``.

    TinyRenderer without lighting effects (ambient 1, no diffuse or specular light), as the
    ``pybullet-camera`` renders: the principal point shifted by half a pixel for TinyRenderer's pixel
    centres, so a point lands where :func:`uvservo.math.projection.project_points` puts it (pixel centres
    at +0.5).

    Parameters
    ----------
    world : uvservo_plugins._pybullet_world.World
    K : (3, 3) array
        Intrinsics, pixels.
    T_world_cam : (4, 4) array
        The camera's pose (x right, y down, z ahead).
    image_size : (width, height) pixels
    supersampling : int
        Render at this many times the resolution and average the blocks (anti-aliasing).
    box : (x0, y0, x1, y1), optional
        Draw only this box of the image (pixels, e.g. :func:`target_box`); the rest is ``background``.
    near_m, far_m : float
        Clipping distances.
    background : int
        Grey level outside ``box``; TinyRenderer clears to 255 where nothing is drawn.

    Returns
    -------
    (height, width) uint8 array
    """
    # the camera module imports this package's world, not the other way round: import on use
    from .cameras.pybullet_camera import opengl_projection, opengl_view

    width, height = int(image_size[0]), int(image_size[1])
    k = int(supersampling)
    if k < 1:
        raise ValueError(f"supersampling must be >= 1, got {supersampling}")
    x0, y0, x1, y1 = (0, 0, width, height) if box is None else box
    Kr = np.array(K, dtype=float)
    Kr[:2] *= k
    Kr[0, 2] -= 0.5 + k * x0
    Kr[1, 2] += 0.5 - k * y0
    w, h = k * (x1 - x0), k * (y1 - y0)
    p = world.p
    _, _, rgba, _, _ = p.getCameraImage(
        w,
        h,
        viewMatrix=opengl_view(np.asarray(T_world_cam, dtype=float)),
        projectionMatrix=opengl_projection(Kr, w, h, near_m, far_m),
        shadow=0,
        lightAmbientCoeff=1.0,
        lightDiffuseCoeff=0.0,
        lightSpecularCoeff=0.0,
        renderer=p.ER_TINY_RENDERER,
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=world.client,
    )
    drawn = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, 0]
    if k > 1:
        drawn = np.rint(drawn.reshape(h // k, k, w // k, k).mean(axis=(1, 3))).astype(np.uint8)
    if box is None:
        return np.ascontiguousarray(drawn)
    image = np.full((height, width), background, dtype=np.uint8)
    image[y0:y1, x0:x1] = drawn
    return image
