"""One PyBullet physics server per process, shared by the PyBullet robot and camera (not a component)."""

from __future__ import annotations

import math
import os
import tempfile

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
    """A DIRECT-mode PyBullet server with at most one robot and one set of marker spheres."""

    def __init__(self):
        import pybullet

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        pybullet.setGravity(0, 0, 0, physicsClientId=self.client)
        self.robot_id: int | None = None
        self._robot_key = None
        self._markers: list[int] = []
        self._marker_key = None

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

    def place_markers(self, points_world: np.ndarray, levels: list[int], radius_m: float) -> None:
        """Spheres of flat grey ``levels`` at ``points_world (N, 3)`` (replacing any earlier ones)."""
        key = (points_world.tobytes(), tuple(levels), radius_m)
        if key == self._marker_key:
            return
        for body in self._markers:
            self.p.removeBody(body, physicsClientId=self.client)
        self._markers = []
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


_world: World | None = None


def world() -> World:
    """The process's shared PyBullet world (connected on first use)."""
    global _world
    if _world is None:
        _world = World()
    return _world
