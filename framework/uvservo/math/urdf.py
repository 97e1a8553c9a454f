"""The kinematic chain of a URDF between two links, read with the standard library's XML parser.

A URDF joint places its child link at ``origin (xyz, rpy)`` in its parent
link's frame, then moves it about (``revolute``, ``continuous``) or along
(``prismatic``) its unit ``axis``, given in that joint frame; a ``fixed``
joint only places it. ``rpy`` is roll, pitch, yaw about the fixed x, y, z
axes: ``R = Rz(yaw) Ry(pitch) Rx(roll)``. Nothing but the joints' origins,
axes, types and limits is read (no meshes, no inertia), and nothing here
needs PyBullet; a URDF given by a name is looked up in PyBullet's data
folder (``pybullet_data``) when that package is installed.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uvservo.math.kinematic_model import KinematicModel

__all__ = ["UrdfJoint", "UrdfChain", "read_urdf", "urdf_joints", "chain_frames", "point_jacobian"]

#: joint types that move, and the one that only places its child
_MOVING = ("revolute", "continuous", "prismatic")
_FIXED = "fixed"


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes
    ----------
    name, type, parent, child : str
        As in the URDF; ``type`` is revolute, continuous, prismatic or fixed.
    T_parent_joint : (4, 4) ndarray
        The joint frame (its ``origin``) in the parent link's frame, m.
    axis : (3,) ndarray
        Unit axis of motion in the joint frame.
    limits : (lower, upper)
        rad (m for prismatic); infinite for a continuous joint, and for a
        revolute or prismatic one without ``lower < upper`` (as PyBullet takes it;
        a missing ``lower`` or ``upper`` is 0, as the URDF specification says).
    lower, upper, velocity, effort : float
        The ``<limit>`` element's attributes as written (rad or m, rad/s or
        m/s, N m or N); NaN where the URDF gives none.
    """

    name: str
    type: str
    parent: str
    child: str
    T_parent_joint: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float]
    lower: float = math.nan
    upper: float = math.nan
    velocity: float = math.nan
    effort: float = math.nan

    @property
    def movable(self) -> bool:
        """Whether the joint takes a position: revolute, continuous or prismatic."""
        return self.type in _MOVING

    def motion(self, q: float) -> np.ndarray:
        """``(4, 4)`` the joint's motion at position ``q`` (rad, or m for prismatic), in the joint frame.

        The identity for a joint that does not move.
        """
        T = np.eye(4)
        if self.type == "prismatic":
            T[:3, 3] = q * self.axis
        elif self.type in ("revolute", "continuous"):
            T[:3, :3] = _axis_rotation(self.axis, q)
        return T


def read_urdf(urdf: str | Path) -> str:
    """The XML text of ``urdf``: the text itself, a file path, or a path inside PyBullet's data folder.

    Raises FileNotFoundError naming every place looked in.
    """
    text = str(urdf)
    if "<robot" in text:
        return text
    path = Path(text).expanduser()
    if path.is_file():
        return path.read_text()
    tried = [str(path)]
    try:
        import pybullet_data
    except ImportError:
        pass
    else:
        data = Path(pybullet_data.getDataPath()) / text
        if data.is_file():
            return data.read_text()
        tried.append(str(data))
    raise FileNotFoundError(
        f"URDF {text!r} not found; looked for {' and '.join(tried)}. Give a file path, or a name inside "
        "PyBullet's data folder such as 'franka_panda/panda.urdf' (the pybullet package installs it)"
    )


def _floats(element, attribute: str, default: str, where: str) -> np.ndarray:
    raw = default if element is None else element.get(attribute, default)
    try:
        values = np.array([float(v) for v in raw.split()])
    except ValueError:
        raise ValueError(f"{where}: {attribute}={raw!r} is not three numbers") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{where}: {attribute}={raw!r} must be three finite numbers")
    return values


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation ``(3, 3)`` by ``angle`` rad about the unit ``axis (3,)`` (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def _limit_attributes(joint, where: str) -> dict[str, float]:
    """The ``<limit>`` attributes lower, upper, velocity and effort of ``joint``; NaN where absent."""
    limit = joint.find("limit")
    out = {}
    for key in ("lower", "upper", "velocity", "effort"):
        raw = None if limit is None else limit.get(key)
        try:
            out[key] = math.nan if raw is None else float(raw)
        except ValueError:
            raise ValueError(f"{where}: limit {key} is {raw!r}, expected a number") from None
    return out


def _limits(kind: str, lower: float, upper: float) -> tuple[float, float]:
    if kind == "continuous" or (math.isnan(lower) and math.isnan(upper)):
        return (-math.inf, math.inf)
    lower, upper = (0.0 if math.isnan(v) else v for v in (lower, upper))
    return (lower, upper) if lower < upper else (-math.inf, math.inf)


def urdf_joints(urdf: str | Path | ET.Element) -> list[UrdfJoint]:
    """Every joint of ``urdf`` (text, path or PyBullet data name, as :func:`read_urdf`, or the parsed
    ``<robot>`` element), in file order.

    Only the robot's own ``<joint>`` elements count, not those a ``<transmission>`` names.

    Raises ValueError for XML that is not a URDF robot, a joint without
    parent or child, or a limit that is not a number.
    """
    if isinstance(urdf, ET.Element):
        root = urdf
    else:
        try:
            root = ET.fromstring(read_urdf(urdf))
        except ET.ParseError as err:
            raise ValueError(f"the URDF is not well-formed XML: {err}") from None
    if root.tag != "robot":
        raise ValueError(f"a URDF's root element is <robot>, got <{root.tag}>")
    joints = []
    for element in root.findall("joint"):
        name = element.get("name", "?")
        where = f"URDF joint {name!r}"
        kind = element.get("type", "")
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise ValueError(f"{where}: needs <parent link=...> and <child link=...>")
        origin = element.find("origin")
        T = np.eye(4)
        T[:3, :3] = _rpy_matrix(*_floats(origin, "rpy", "0 0 0", where))
        T[:3, 3] = _floats(origin, "xyz", "0 0 0", where)
        axis = _floats(element.find("axis"), "xyz", "1 0 0", where)
        norm = float(np.linalg.norm(axis))
        if kind in _MOVING and norm == 0.0:
            raise ValueError(f"{where}: the axis must not be zero")
        limit = _limit_attributes(element, where)
        joints.append(
            UrdfJoint(
                name, kind, parent.get("link"), child.get("link"), T, axis / (norm or 1.0),
                _limits(kind, limit["lower"], limit["upper"]), **limit,
            )
        )
    return joints


def chain_frames(
    path, positions, T_start: np.ndarray | None = None
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, bool]]]:
    """Walk the joints ``path`` (parent to child) at ``positions``, one per joint of it that is not fixed.

    Parameters
    ----------
    path : sequence of UrdfJoint
        Joints from a link down to another; fixed ones only place their child.
    positions : iterable of float
        rad (m for prismatic), one per joint of ``path`` that is not fixed, in order.
    T_start : (4, 4) ndarray, optional
        The first link's pose in the frame the result is given in; default the identity.

    Returns
    -------
    T : (4, 4) ndarray
        The last link's pose.
    axes : list of (origin (3,), axis (3,), prismatic)
        Each moving joint's origin (m) and unit axis, in the same frame.
    """
    values = iter(positions)
    T = np.eye(4) if T_start is None else np.array(T_start, dtype=float)
    axes = []
    for j in path:
        T = T @ j.T_parent_joint
        if j.type == _FIXED:
            continue
        value = next(values)
        axes.append((T[:3, 3].copy(), T[:3, :3] @ j.axis, j.type == "prismatic"))
        T = T @ j.motion(value)
    return T, axes


def point_jacobian(axes, p: np.ndarray, n: int | None = None, columns=None) -> np.ndarray:
    """Geometric Jacobian ``(6, n)`` of the point ``p (3,)`` m moved by the joint ``axes`` of :func:`chain_frames`.

    Rows: linear (m/rad) then angular (rad/rad) velocity, in the frame of ``axes``. ``columns`` gives each
    axis's column (default: in order; -1 leaves the axis out), ``n`` the number of columns (default: one
    per axis).
    """
    columns = range(len(axes)) if columns is None else columns
    J = np.zeros((6, len(axes) if n is None else n))
    for (origin, axis, prismatic), k in zip(axes, columns):
        if k < 0:
            continue
        if prismatic:
            J[:3, k] = axis
        else:
            J[:3, k] = np.cross(axis, p - origin)
            J[3:, k] = axis
    return J


class UrdfChain(KinematicModel):
    """The joints of a URDF from ``base_link`` to ``ee_link``, as a :class:`KinematicModel`.

    The flange is ``ee_link``'s frame; the base is ``base_link``'s. The
    model's joints are the moving joints on the path between them, in order
    from the base (fixed joints on the path place the links, and take no q).

    Parameters
    ----------
    urdf : str or Path
        The URDF: a file path, a name inside PyBullet's data folder
        (``"kuka_iiwa/model.urdf"``), or the XML text itself.
    base_link : str, optional
        Default: the URDF's root link (the one that is no joint's child).
    ee_link : str, optional
        Default: the one leaf link below ``base_link``; an error when there
        are several (a gripper's fingers, say), naming them.

    Raises
    ------
    ValueError
        A link that is not in the URDF, ``base_link`` not above ``ee_link``,
        or a joint of a type other than revolute, continuous, prismatic and
        fixed on the path.
    """

    def __init__(self, urdf: str | Path, base_link: str | None = None, ee_link: str | None = None):
        joints = urdf_joints(urdf)
        by_child = {j.child: j for j in joints}
        links = {j.parent for j in joints} | set(by_child)
        roots = sorted(links - set(by_child))
        if base_link is None:
            if len(roots) != 1:
                raise ValueError(f"the URDF has {len(roots)} root links {roots}; give base_link")
            base_link = roots[0]
        for what, link in (("base_link", base_link), ("ee_link", ee_link)):
            if link is not None and link not in links:
                raise ValueError(f"{what} {link!r} is not a link of the URDF; its links: {', '.join(sorted(links))}")
        if ee_link is None:
            ee_link = self._only_leaf(joints, base_link)
        path = []
        link = ee_link
        while link != base_link:
            if link not in by_child or len(path) > len(joints):  # the second: a loop of joints
                raise ValueError(f"base_link {base_link!r} is not above ee_link {ee_link!r} in the URDF")
            path.append(by_child[link])
            link = by_child[link].parent
        path.reverse()
        for j in path:
            if j.type not in _MOVING + (_FIXED,):
                raise ValueError(
                    f"URDF joint {j.name!r} between {base_link!r} and {ee_link!r} is of type {j.type!r}; "
                    "a chain takes revolute, continuous, prismatic and fixed joints"
                )
        self.base_link, self.ee_link = base_link, ee_link
        self.name = f"{base_link}..{ee_link}"
        self.path: tuple[UrdfJoint, ...] = tuple(path)
        self.joints: tuple[UrdfJoint, ...] = tuple(j for j in path if j.type in _MOVING)
        if not self.joints:
            raise ValueError(f"no moving joint lies between {base_link!r} and {ee_link!r}")
        self._limits = np.array([j.limits for j in self.joints], dtype=float)

    @staticmethod
    def _only_leaf(joints: list[UrdfJoint], base_link: str) -> str:
        children: dict[str, list[str]] = {}
        for j in joints:
            children.setdefault(j.parent, []).append(j.child)
        leaves, stack = [], [base_link]
        while stack:
            link = stack.pop()
            below = children.get(link, [])
            leaves += [] if below else [link]
            stack += below
        if len(leaves) != 1:
            raise ValueError(f"the URDF branches below {base_link!r} into {sorted(leaves)}; give ee_link")
        return leaves[0]

    @property
    def joint_names(self) -> list[str]:
        """The moving joints' names, in the order of ``q``."""
        return [j.name for j in self.joints]

    @property
    def joint_limits(self) -> np.ndarray:
        return self._limits.copy()

    def _q(self, q) -> list[float]:
        q = np.asarray(q, dtype=float)
        n = len(self.joints)
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{self.name}: q must be a finite ({n},) vector, got {q!r}")
        return q.tolist()

    def _frames(self, q) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, bool]]]:
        """The flange pose ``(4, 4)`` and each moving joint's ``(origin (3,), axis (3,), prismatic)`` in the base frame."""
        return chain_frames(self.path, self._q(q))

    def T_base_flange(self, q: np.ndarray) -> np.ndarray:
        """Pose ``(4, 4)`` of ``ee_link`` in ``base_link``'s frame at joints ``q (n,)``."""
        return self._frames(q)[0]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian ``(6, n)`` of ``ee_link``'s origin in ``base_link``'s frame at ``q (n,)``."""
        T, axes = self._frames(q)
        return point_jacobian(axes, T[:3, 3])
