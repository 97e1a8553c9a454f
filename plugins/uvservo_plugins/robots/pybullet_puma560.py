"""The PUMA 560 simulated in PyBullet, built from the same DH table.

The arm is a URDF generated from the DH model and the camera mount, loaded
into the process's shared PyBullet world, so a ``pybullet-camera`` renders
what this arm's camera sees. ``mode = "kinematic"`` sets the joints to
``q + qdot dt`` exactly; ``mode = "dynamic"`` drives PyBullet's joint
velocity motors for ``dt`` (at ``physics_rate_hz``) and reads back where the
joints got to. The camera pose is PyBullet's forward kinematics of the
camera link, independent of uvservo's own.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.errors import JointLimitError

from .._pybullet_world import dh_urdf, world
from .puma560 import Puma560Robot, Puma560RobotConfig

__all__ = ["PybulletPuma560Robot", "PybulletPuma560RobotConfig"]


class PybulletPuma560RobotConfig(Puma560RobotConfig):
    mode: Literal["kinematic", "dynamic"] = Field(
        "kinematic", description="'kinematic': joints set exactly; 'dynamic': velocity motors over dt"
    )
    physics_rate_hz: float = Field(240.0, gt=0, description="simulation steps per second in 'dynamic' mode")
    max_joint_torque_nm: float = Field(500.0, gt=0, description="motor force limit in 'dynamic' mode")


class PybulletPuma560Robot(Puma560Robot):
    """Eye-in-hand PUMA 560 in PyBullet (no visual geometry: only the scene renders)."""

    Config = PybulletPuma560RobotConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self._world = world()
        self._p = self._world.p
        self._body = self._world.load_robot(dh_urdf(self._dh, self._limits, self._T_flange_cam))
        self._joints = list(range(6))
        self._camera_link = 6
        self._client = self._world.client
        self._write(self._q)

    def _write(self, q: np.ndarray) -> None:
        for j, v in zip(self._joints, q):
            self._p.resetJointState(self._body, j, float(v), 0.0, physicsClientId=self._client)

    def _read(self) -> np.ndarray:
        states = self._p.getJointStates(self._body, self._joints, physicsClientId=self._client)
        return np.array([s[0] for s in states])

    def reset(self, q) -> None:
        super().reset(q)
        self._write(self._q)

    def apply_velocity(self, qdot, dt: float) -> None:
        if self.config.mode == "kinematic":
            super().apply_velocity(qdot, dt)
            self._write(self._q)
            return
        qdot, dt, _ = self._step(qdot, dt)
        p, c = self._p, self._client
        steps = int(round(dt * self.config.physics_rate_hz))
        p.setTimeStep(1.0 / self.config.physics_rate_hz, physicsClientId=c)
        p.setJointMotorControlArray(
            self._body, self._joints, p.VELOCITY_CONTROL, targetVelocities=qdot.tolist(),
            forces=[self.config.max_joint_torque_nm] * 6, physicsClientId=c,
        )
        for _ in range(steps):
            p.stepSimulation(physicsClientId=c)
        p.setJointMotorControlArray(
            self._body, self._joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * 6,
            forces=[self.config.max_joint_torque_nm] * 6, physicsClientId=c,
        )
        q = self._read()
        outside = (q < self._limits[:, 0]) | (q > self._limits[:, 1])
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            self._write(self._q)
            raise JointLimitError(f"apply_velocity: joint {j + 1} overshot its limit in the dynamic simulation")
        self._q = q
        # the next step starts from rest, as a velocity-commanded arm between steps
        self._write(self._q)

    def camera_pose(self) -> np.ndarray:
        state = self._p.getLinkState(
            self._body, self._camera_link, computeForwardKinematics=True, physicsClientId=self._client
        )
        pos, quat = state[4], state[5]
        R = np.array(self._p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = pos
        return T
