"""One PyBullet physics server per process, shared by the PyBullet robot and camera (not a component).

The world holds at most one robot and one target: marker spheres
(:meth:`World.place_markers`) or a textured tag target
(:meth:`World.place_tags`); placing one removes the other.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile

import cv2
import numpy as np

__all__ = ["World", "world", "dh_urdf"]


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed x, y, z) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put it all in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _origin(T: np.ndarray) -> str:
    x, y, z = T[:3, 3]
    r, p, w = _rpy(T[:3, :3])
    return f'<origin xyz="{x:.12g} {y:.12g} {z:.12g}" rpy="{r:.12g} {p:.12g} {w:.12g}"/>'


def dh_urdf(dh: np.ndarray, limits: np.ndarray, T_flange_cam: np.ndarray, name: str = "puma560") -> str:
    """A URDF of a serial arm from its standard DH table ``(n, 4)`` ``[a, alpha, d, offset]``.

    Link ``k`` is the frame after joint ``k``'s rotation; joint ``k + 1``'s
    fixed origin is link ``k``'s ``Tz(d) Tx(a) Rx(alpha)``, and a fixed joint
    carries the camera link at ``T_flange_cam``. Links have inertia but no
    visual geometry, so that only the scene shows in rendered images.
    """
    def link(lname: str) -> str:
        return (
            f'<link name="{lname}"><inertial><mass value="1.0"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )

    def fixed_part(a, alpha, d) -> np.ndarray:
        ca, sa = math.cos(alpha), math.sin(alpha)
        return np.array([[1, 0, 0, a], [0, ca, -sa, 0], [0, sa, ca, d], [0, 0, 0, 1.0]])

    parts = [f'<?xml version="1.0"?><robot name="{name}">', link("base")]
    parent, T_parent = "base", np.eye(4)
    for k, (a, alpha, d, offset) in enumerate(dh):
        child = f"link{k + 1}"
        lo, hi = limits[k]
        offset_rot = np.eye(4)
        offset_rot[:2, :2] = [[math.cos(offset), -math.sin(offset)], [math.sin(offset), math.cos(offset)]]
        parts.append(link(child))
        parts.append(
            f'<joint name="joint{k + 1}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'{_origin(T_parent @ offset_rot)}<axis xyz="0 0 1"/>'
            f'<limit lower="{lo:.12g}" upper="{hi:.12g}" effort="1000" velocity="10"/></joint>'
        )
        parent, T_parent = child, fixed_part(a, alpha, d)
    parts.append(link("camera"))
    parts.append(
        f'<joint name="camera_mount" type="fixed"><parent link="{parent}"/><child link="camera"/>'
        f"{_origin(T_parent @ T_flange_cam)}</joint>"
    )
    parts.append("</robot>")
    return "".join(parts)


class World:
    """A DIRECT-mode PyBullet server with at most one robot and one target (marker spheres or a tag target)."""

    def __init__(self):
        import pybullet

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        pybullet.setGravity(0, 0, 0, physicsClientId=self.client)
        self.robot_id: int | None = None
        self._robot_key = None
        self._markers: list[int] = []
        self._marker_key = None
        self._tag_bodies: list[int] = []
        self._tag_target = None
        self._T_world_target: np.ndarray | None = None
        # PyBullet cannot unload a texture: each distinct face image is loaded once and reused
        self._textures: dict[str, int] = {}
        self._face_shapes: dict[tuple, int] = {}
        #: how many textures this world has loaded into PyBullet (it never unloads one)
        self.textures_loaded = 0

    def load_robot(self, urdf: str) -> int:
        """Load the robot described by ``urdf`` (once per distinct URDF); its body id."""
        if self._robot_key == urdf:
            return self.robot_id
        if self.robot_id is not None:
            self.p.removeBody(self.robot_id, physicsClientId=self.client)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(urdf)
            path = f.name
        try:
            self.robot_id = self.p.loadURDF(
                path, useFixedBase=True, flags=self.p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.client
            )
        finally:
            os.unlink(path)
        self._robot_key = urdf
        return self.robot_id

    @property
    def target_kind(self) -> str | None:
        """What the world shows as the target: "markers", "tags", or None."""
        if self._tag_target is not None:
            return "tags"
        if self._marker_key is not None:
            return "markers"
        return None

    def place_markers(self, points_world: np.ndarray, levels: list[int], radius_m: float) -> None:
        """Spheres of flat grey ``levels`` at ``points_world (N, 3)`` (replacing any earlier ones, or a tag target)."""
        key = (points_world.tobytes(), tuple(levels), radius_m)
        if key == self._marker_key:
            return
        self._remove_tags()
        self._remove_markers()
        for point, level in zip(points_world, levels):
            g = level / 255.0
            shape = self.p.createVisualShape(
                self.p.GEOM_SPHERE, radius=radius_m, rgbaColor=[g, g, g, 1.0], physicsClientId=self.client
            )
            body = self.p.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=shape, basePosition=point.tolist(), physicsClientId=self.client
            )
            self._markers.append(body)
        self._marker_key = key

    def place_tags(self, target, T_world_target: np.ndarray) -> None:
        """Show the tag target ``target`` at ``T_world_target (4, 4)``, replacing any markers or earlier target.

        Each face is a textured mesh (:func:`~uvservo_plugins._pybullet_tags.face_mesh`) placed at
        ``T_world_target @ face.T_target_face``: rendered through a pinhole, the tags' corners land where
        ``target.transformed(T_world_target)`` projects. Placing the same target object again at another
        pose only moves its bodies (a target carried by the robot); the textures are written as PNG files
        in a temporary directory that is removed once PyBullet has read them.

        Parameters
        ----------
        target : uvservo_plugins.tags.TagTarget
        T_world_target : (4, 4) array
            The target's pose in the world, metres.
        """
        from .tags import TagTarget

        if not isinstance(target, TagTarget):
            raise TypeError(f"place_tags expects a TagTarget (uvservo_plugins.tags), got {type(target).__name__}")
        T = np.asarray(T_world_target, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_target must be a finite (4, 4) transform, got shape {T.shape}")
        if target is self._tag_target:
            if not np.array_equal(T, self._T_world_target):
                self._move_tags(T)
            return
        self._remove_markers()
        self._remove_tags()
        textures = self._load_textures(target)
        for face, texture in zip(target.faces, textures):
            shape = self._face_shape(face)
            position, orientation = _pose(T @ face.T_target_face)
            body = self.p.createMultiBody(
                baseMass=0.0,
                baseVisualShapeIndex=shape,
                basePosition=position,
                baseOrientation=orientation,
                physicsClientId=self.client,
            )
            self.p.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=self.client)
            self._tag_bodies.append(body)
        self._tag_target = target
        self._T_world_target = T.copy()

    def tag_outline_world(self) -> np.ndarray:
        """``(4 F, 3)`` the corners of every face of the placed tag target in the world, metres (none: ``(0, 3)``)."""
        from ._pybullet_tags import outline_world

        if self._tag_target is None:
            return np.zeros((0, 3))
        return outline_world(self._tag_target, self._T_world_target)

    def remove_target(self) -> None:
        """Remove the markers or tag target, leaving the robot alone."""
        self._remove_markers()
        self._remove_tags()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has disconnected this world from its server."""
        return self.client is None

    def close(self) -> None:
        """Disconnect from the server (its bodies and textures go with it); calling it again does nothing."""
        if self.client is None:
            return
        self.p.disconnect(physicsClientId=self.client)
        self.client = None
        self.robot_id, self._robot_key = None, None
        self._markers, self._marker_key = [], None
        self._tag_bodies, self._tag_target, self._T_world_target = [], None, None
        self._textures, self._face_shapes = {}, {}

    def _remove_markers(self) -> None:
        for body in self._markers:
            self.p.removeBody(body, physicsClientId=self.client)
        self._markers = []
        self._marker_key = None

    def _remove_tags(self) -> None:
        for body in self._tag_bodies:
            self.p.removeBody(body, physicsClientId=self.client)
        self._tag_bodies = []
        self._tag_target = None
        self._T_world_target = None

    def _move_tags(self, T: np.ndarray) -> None:
        for body, face in zip(self._tag_bodies, self._tag_target.faces):
            position, orientation = _pose(T @ face.T_target_face)
            self.p.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=self.client)
        self._T_world_target = T.copy()

    def _face_shape(self, face) -> int:
        """The visual shape of a face of this size and texture size (shared by every face alike)."""
        from ._pybullet_tags import face_mesh

        key = (face.size_m, face.texture.shape[:2])
        shape = self._face_shapes.get(key)
        if shape is None:
            shape = self.p.createVisualShape(
                self.p.GEOM_MESH, rgbaColor=[1.0, 1.0, 1.0, 1.0], physicsClientId=self.client, **face_mesh(face)
            )
            if shape < 0:
                raise RuntimeError(f"PyBullet could not create the mesh of a tag face of {face.size_m} m")
            self._face_shapes[key] = shape
        return shape

    def _load_textures(self, target) -> list[int]:
        """Texture ids of the target's faces, loading the images PyBullet does not have yet."""
        missing: dict[str, np.ndarray] = {}
        digests = []
        for face in target.faces:
            image = np.ascontiguousarray(face.texture, dtype=np.uint8)
            digest = hashlib.sha1(repr(image.shape).encode() + image.tobytes()).hexdigest()
            digests.append(digest)
            if digest not in self._textures:
                missing[digest] = image
        if missing:
            with tempfile.TemporaryDirectory(prefix="uvservo-tags-") as folder:
                for digest, image in missing.items():
                    path = os.path.join(folder, f"{digest}.png")
                    if not cv2.imwrite(path, image):
                        raise RuntimeError(f"could not write a tag texture to {path}")
                    texture = self.p.loadTexture(path, physicsClientId=self.client)
                    if texture < 0:
                        raise RuntimeError(f"PyBullet could not load the tag texture {path}")
                    self._textures[digest] = texture
                    self.textures_loaded += 1
        return [self._textures[d] for d in digests]


def _pose(T: np.ndarray) -> tuple[list[float], list[float]]:
    """PyBullet's position and ``(x, y, z, w)`` quaternion of a rigid transform ``(4, 4)``."""
    from scipy.spatial.transform import Rotation

    return T[:3, 3].tolist(), Rotation.from_matrix(T[:3, :3]).as_quat().tolist()


_world: World | None = None


def world() -> World:
    """The process's shared PyBullet world (connected on first use, and again after :meth:`World.close`)."""
    global _world
    if _world is None or _world.closed:
        _world = World()
    return _world
