"""Serial-arm kinematics, in one namespace: the public names of its modules.

- :mod:`uvservo.math.dh`: standard DH forward kinematics and the geometric Jacobian;
- :mod:`uvservo.math.ik`: inverse kinematics (numerical, along the pose path);
- :mod:`uvservo.math.puma560`: the PUMA 560's DH table, limits and closed form;
- :mod:`uvservo.math.kinematic_model`: :class:`KinematicModel`, the interface
  a calibrated servo reads, and :class:`DHModel`;
- :mod:`uvservo.math.urdf`: :class:`UrdfChain`, the model of a URDF's joints.
"""

from __future__ import annotations

from uvservo.math.dh import DHChain, dh_transform, forward_kinematics, geometric_jacobian, link_frames
from uvservo.math.ik import _rotvec  # noqa: F401 (the fast path its equivalence tests compare with scipy's)
from uvservo.math.ik import interpolate_poses, inverse_kinematics, inverse_kinematics_path, pose_residual
from uvservo.math.kinematic_model import DHModel, KinematicModel
from uvservo.math.puma560 import PUMA560_DH, PUMA560_JOINT_LIMITS_RAD, puma560_ik_solutions, puma560_model
from uvservo.math.urdf import UrdfChain

__all__ = [
    "PUMA560_DH",
    "PUMA560_JOINT_LIMITS_RAD",
    "dh_transform",
    "link_frames",
    "forward_kinematics",
    "DHChain",
    "geometric_jacobian",
    "pose_residual",
    "interpolate_poses",
    "inverse_kinematics",
    "inverse_kinematics_path",
    "puma560_ik_solutions",
    "puma560_model",
    "KinematicModel",
    "DHModel",
    "UrdfChain",
]
