"""The kinematic model of a serial arm, as a calibrated servo assumes it: base to flange.

:class:`KinematicModel` is the interface: the flange pose ``T_base_flange(q)``
and its geometric Jacobian, the joint count and the joint limits. Two
implementations ship: :class:`DHModel`, a standard DH table (the PUMA 560's is
:func:`uvservo.math.puma560.puma560_model`), and
:class:`uvservo.math.urdf.UrdfChain`, the joints between two links of a URDF.

The *flange* is whatever frame the model ends in (the last DH frame, or the
URDF's end-effector link); a tool or camera is mounted on it by a hand-eye
transform ``T_flange_cam`` that the model does not hold. Joint vectors are
``(n,)``, radians for revolute joints and metres for prismatic ones.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from uvservo.math.dh import _check_dh, _check_limits, forward_kinematics, geometric_jacobian

__all__ = ["KinematicModel", "DHModel"]


class KinematicModel(ABC):
    """A serial arm's forward kinematics and geometric Jacobian, from its base frame to its flange.

    Subclasses implement :attr:`joint_limits`,
    :meth:`T_base_flange` and :meth:`jacobian`; :meth:`flange_jacobian`
    follows from them.
    """

    #: the model's name in messages
    name: str = "model"

    @property
    @abstractmethod
    def joint_limits(self) -> np.ndarray:
        """``(n, 2)`` lower and upper joint limits (rad, or m for a prismatic joint); infinite where unlimited."""

    @property
    def n_joints(self) -> int:
        """Number of joints ``n`` the model moves: one per row of :attr:`joint_limits`."""
        return len(self.joint_limits)

    @abstractmethod
    def T_base_flange(self, q: np.ndarray) -> np.ndarray:
        """Pose ``(4, 4)`` of the flange in the base frame at joints ``q (n,)``."""

    @abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian ``(6, n)`` of the flange at ``q (n,)``, in the base frame.

        Rows 0-2 map joint rates to the flange origin's linear velocity
        (m/s), rows 3-5 to its angular velocity (rad/s).
        """

    def flange_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``eJe (6, n)``: joint rates to the flange twist ``(v, omega)`` expressed in the flange frame."""
        R = self.T_base_flange(q)[:3, :3]
        J = self.jacobian(q)
        return np.vstack([R.T @ J[:3], R.T @ J[3:]])

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.n_joints} joints)"


class DHModel(KinematicModel):
    """A serial arm of revolute joints given by a standard DH table; the flange is its last frame.

    Parameters
    ----------
    dh : (n, 4) array_like
        DH table ``[a, alpha, d, offset]`` (m, rad), the convention of :mod:`uvservo.math.dh`.
    joint_limits : (n, 2) array_like, optional
        Lower and upper limits, rad; unlimited when omitted.
    name : str
        The model's name in messages.
    """

    def __init__(self, dh, joint_limits=None, name: str = "dh"):
        self._dh = _check_dh(dh).copy()
        self._dh.flags.writeable = False
        n = len(self._dh)
        if joint_limits is None:
            joint_limits = np.tile([-np.inf, np.inf], (n, 1))
        self._limits = _check_limits(joint_limits, n).copy()
        self.name = name

    @property
    def dh(self) -> np.ndarray:
        """The DH table ``(n, 4)`` (read-only)."""
        return self._dh

    @property
    def joint_limits(self) -> np.ndarray:
        return self._limits.copy()

    def T_base_flange(self, q: np.ndarray) -> np.ndarray:
        return forward_kinematics(self._dh, q)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return geometric_jacobian(self._dh, q)
