"""Any serial arm described by a URDF, simulated in PyBullet, with an eye-in-hand camera.

The URDF is a file path or a name inside PyBullet's data folder
(``pybullet_data.getDataPath()``): ``"franka_panda/panda.urdf"`` (7 joints),
``"kuka_iiwa/model.urdf"`` (7) or ``"xarm/xarm6_robot.urdf"`` (6). It is
loaded into the process's shared PyBullet world as written, with four changes:

- the visual and collision geometry is dropped (only the scene shows in
  rendered images, as with ``pybullet-puma560``) unless ``visual_geometry``;
- the movable joints not in ``joints`` become fixed joints, frozen at 0 or at
  the limit nearest 0 (the Panda's fingers, closed);
- a camera link is fixed to ``ee_link`` at ``camera_translation_m`` /
  ``camera_rotation_deg`` (its z axis the optical axis, x right, y down);
- the root link is fixed in the world at ``base_translation_m`` /
  ``base_rotation_deg``.

The servo loop sees what a real arm's controller gives: joint angles (read
from PyBullet's joint states) and velocity commands of length n (6 or 7).
``mode = "kinematic"`` sets the joints to ``q + qdot dt`` exactly;
``mode = "dynamic"`` drives PyBullet's joint velocity motors for ``dt`` at
``physics_rate_hz`` and reads back where the joints got to.

The simulation's side: the true camera pose is PyBullet's link state of the
camera link (single precision, ~1e-7 m); inverse kinematics for teaching
starts from PyBullet's ``calculateInverseKinematics`` (null space toward the
seed) and refines it by damped least squares on the camera link's geometric
Jacobian (``calculateJacobian``'s, computed from the URDF chain in double
precision: PyBullet's own is kept per body id and goes stale when the shared
world reuses the id for another robot), measured on a double-precision forward
kinematics of the chain, to 1e-9 m and 1e-9 rad; a redundant arm's refinement
moves in the null space toward the seed, so the goal configuration stays near
the start.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from uvservo.config import ComponentConfig
from uvservo.errors import ConfigError, JointLimitError, UnreachableError
from uvservo.math.kinematics import interpolate_poses, pose_residual
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.math.urdf import UrdfChain, UrdfJoint, chain_frames, point_jacobian, urdf_joints

from .._pybullet_world import world
from ._joint_state import JointStateRobot, finite_fields

__all__ = [
    "PybulletUrdfRobot",
    "PybulletUrdfRobotConfig",
    "UrdfJoint",
    "UrdfArm",
    "resolve_urdf",
    "read_urdf",
    "SHIPPED_ARMS",
]

Vec3 = tuple[float, float, float]

#: Names of the camera link and its mount joint added to the URDF.
CAMERA_LINK = "uvservo_camera"
#: Name of the world link the URDF's root is fixed to.
WORLD_LINK = "uvservo_world"

#: The IK's accepted position (m) and rotation (rad) error.
IK_TOLERANCE = 1e-9

#: PyBullet clients in which a robot body was replaced by another: PyBullet's IK there may use the model of
#: the body that had the same id before, so only the refinement from the seed runs
_REPLACED: set[int] = set()


@dataclass(frozen=True)
class ArmDefaults:
    """Defaults of a shipped arm: its arm joints, end-effector link and start configuration (rad)."""

    joints: tuple[str, ...]
    ee_link: str
    q_start_rad: tuple[float, ...]


#: Defaults for the arms in PyBullet's data folder, by their name in it. The starts hold the camera
#: (6 cm along the ee link's z axis by default) 0.4-0.7 m above the base plane, looking straight down,
#: with the last joint turned 0.4-1.2 rad from the centre of its range, so that the paper's motion F
#: (170 deg about and 50 cm along the optical axis, toward a target 1 m ahead) stays within the joint
#: limits and away from singular configurations: each arm servos F on the marker target (Panda: 357
#: iterations, iiwa: 289, xArm 6: 385, with examples/configs/panda_markers.toml and robot.urdf set).
SHIPPED_ARMS: dict[str, ArmDefaults] = {
    "franka_panda/panda.urdf": ArmDefaults(
        tuple(f"panda_joint{k}" for k in range(1, 8)),
        "panda_hand",
        (0.0, -0.3, 0.0, -1.9, 0.0, 1.6, -0.4),
    ),
    "kuka_iiwa/model.urdf": ArmDefaults(
        tuple(f"lbr_iiwa_joint_{k}" for k in range(1, 8)),
        "lbr_iiwa_link_7",
        (0.0, 0.26, 0.0, -1.12, 0.0, 1.76, -1.2),
    ),
    "xarm/xarm6_robot.urdf": ArmDefaults(
        tuple(f"joint{k}" for k in range(1, 7)),
        "link6",
        (0.0, -0.4, -0.9, 0.0, 1.3, -1.2),
    ),
}


# ------------------------------------------------------------------ the URDF, parsed


def _data_path() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def resolve_urdf(urdf: str) -> Path:
    """The URDF file ``urdf`` names: a path (absolute, or relative to the working directory), else a name inside
    PyBullet's data folder.

    Raises
    ------
    ConfigError
        When neither exists; the message names both places looked at.
    """
    path = Path(os.path.expanduser(urdf))
    if path.is_file():
        return path.resolve()
    data = _data_path()
    inside = data / urdf
    if not path.is_absolute() and inside.is_file():
        return inside.resolve()
    looked = [str(path.resolve())] + ([] if path.is_absolute() else [str(inside)])
    raise ConfigError(
        f"URDF {urdf!r} not found: looked for {' and '.join(looked)} (a path, then a name inside PyBullet's data "
        f"folder {data}); shipped arms: {', '.join(SHIPPED_ARMS)}"
    )


def _matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of a rotation matrix (the inverse of the URDF's ``Rz(yaw) Ry(pitch) Rx(roll)``)."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])  # gimbal lock: all in yaw


def _set_origin(element, T: np.ndarray) -> None:
    origin = element.find("origin")
    if origin is None:
        origin = ET.SubElement(element, "origin")
    origin.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    origin.set("rpy", " ".join(repr(float(v)) for v in _matrix_rpy(T[:3, :3])))


def read_urdf(path: Path) -> tuple[ET.ElementTree, list[UrdfJoint], list[str]]:
    """Parse the URDF at ``path``: its tree, its joints in file order (:func:`uvservo.math.urdf.urdf_joints`),
    and its link names in file order.

    Raises ConfigError for a file that is not a URDF or a joint it cannot read.
    """
    try:
        tree = ET.parse(path)
    except (ET.ParseError, OSError) as err:
        raise ConfigError(f"cannot read the URDF {path}: {err}") from None
    robot = tree.getroot()
    if robot.tag != "robot":
        raise ConfigError(f"{path} is not a URDF: its root element is <{robot.tag}>, expected <robot>")
    links = [link.get("name") for link in robot.findall("link")]
    try:
        joints = urdf_joints(robot)
    except ValueError as err:
        raise ConfigError(f"{path.name}: {err}") from None
    return tree, joints, links


@dataclass(frozen=True)
class UrdfArm:
    """The chain of a URDF from its root link to the camera, in double precision.

    On top of :class:`uvservo.math.urdf.UrdfChain`'s path: the joints in the order of q, the movable joints
    not driven (frozen), the base pose and the camera mount.

    Attributes
    ----------
    chain : list of UrdfJoint
        The joints from the root link to ``ee_link``, in order (:attr:`UrdfChain.path`).
    q_index : (len(chain),) int array
        For each joint of the chain, its index in the used joints' vector q, or -1 for a fixed or frozen one.
    T_world_root, T_ee_cam : (4, 4) arrays
        The base pose and the camera mount.
    frozen : dict
        Positions of the chain's movable joints that are not used (rad or m).
    """

    chain: list
    q_index: np.ndarray
    T_world_root: np.ndarray
    T_ee_cam: np.ndarray
    frozen: dict

    def _frames(self, q: np.ndarray):
        positions = [
            float(q[k]) if k >= 0 else self.frozen.get(joint.name, 0.0)
            for joint, k in zip(self.chain, self.q_index.tolist())
            if joint.movable
        ]
        return chain_frames(self.chain, positions, self.T_world_root)

    def ee_pose(self, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` the end-effector link's pose in the world at joints ``q (n,)``."""
        return self._frames(q)[0]

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` the camera's pose ``T_world_cam`` at joints ``q (n,)``."""
        return self.ee_pose(q) @ self.T_ee_cam

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``(6, n)`` geometric Jacobian of the camera at ``q (n,)``: linear (m/rad) then angular (rad/rad)
        velocity, world frame (PyBullet's ``calculateJacobian`` convention), in double precision."""
        T, axes = self._frames(q)
        columns = [k for joint, k in zip(self.chain, self.q_index.tolist()) if joint.movable]
        return point_jacobian(axes, (T @ self.T_ee_cam)[:3, 3], int(self.q_index.max()) + 1, columns)


def _leaf_link(joints: list[UrdfJoint], links: list[str]) -> str:
    """The last link of the chain: the last link in file order that is no joint's parent, reached by the most
    movable joints."""
    parents = {j.parent for j in joints}
    by_child = {j.child: j for j in joints}

    def depth(link):
        d = 0
        while link in by_child:
            d += by_child[link].movable
            link = by_child[link].parent
        return d

    leaves = [name for name in links if name not in parents]
    best = max((depth(name) for name in leaves), default=0)
    return [name for name in leaves if depth(name) == best][-1]


# ------------------------------------------------------------------ config


def _shipped(urdf: str) -> ArmDefaults | None:
    key = urdf.replace(os.sep, "/")
    if key in SHIPPED_ARMS:
        return SHIPPED_ARMS[key]
    try:
        rel = Path(urdf).resolve().relative_to(_data_path().resolve()).as_posix()
    except ValueError:
        return None
    return SHIPPED_ARMS.get(rel)


class PybulletUrdfRobotConfig(ComponentConfig):
    """Configuration of :class:`PybulletUrdfRobot`.

    For the three shipped arms (:data:`SHIPPED_ARMS`) ``joints``, ``ee_link`` and ``q_start_rad`` default to
    that arm's: the Panda's seven arm joints (its two finger joints fixed, closed) on ``panda_hand``; the
    KUKA iiwa's seven on ``lbr_iiwa_link_7``; the xArm 6's six on ``link6``. For any other URDF, ``joints``
    defaults to every movable joint on the chain to ``ee_link``, in URDF order, ``ee_link`` to the last link
    of the chain, and ``q_start_rad`` must be given.
    """

    urdf: str = Field(
        "franka_panda/panda.urdf",
        description="the URDF: a path, or a name inside PyBullet's data folder ('franka_panda/panda.urdf', "
        "'kuka_iiwa/model.urdf', 'xarm/xarm6_robot.urdf')",
    )
    joints: tuple[str, ...] | None = Field(
        None,
        description="names of the joints the servo drives, in the order of q; the other movable joints are "
        "fixed at 0 (or the limit nearest 0). Default: the shipped arm's arm joints, else every movable joint on "
        "the chain to ee_link in URDF order",
    )
    ee_link: str | None = Field(
        None, description="the link the camera is mounted on; default: the shipped arm's, else the chain's last link"
    )
    camera_translation_m: Vec3 = Field((0.0, 0.0, 0.06), description="camera centre in the ee_link frame, metres")
    camera_rotation_deg: Vec3 = Field(
        (0.0, 0.0, 0.0),
        description="camera orientation in the ee_link frame, scipy 'xyz' Euler angles, degrees (z the optical "
        "axis, x right, y down)",
    )
    q_start_rad: tuple[float, ...] | None = Field(
        None, description="joint positions a run starts from, rad (n,); default: the shipped arm's; required otherwise"
    )
    base_translation_m: Vec3 = Field((0.0, 0.0, 0.0), description="the URDF root link's position in the world, m")
    base_rotation_deg: Vec3 = Field(
        (0.0, 0.0, 0.0), description="the URDF root link's orientation in the world, scipy 'xyz' Euler angles, deg"
    )
    continuous_limit_rad: float = Field(
        2 * math.pi,
        gt=0,
        description="a continuous joint (or a revolute joint whose URDF gives no limits) is limited to "
        "+- this, rad",
    )
    enforce_velocity_limits: bool = Field(
        True,
        description="refuse (JointLimitError, no motion) a command faster than a joint's URDF velocity limit, "
        "as an arm's controller does",
    )
    mode: Literal["kinematic", "dynamic"] = Field(
        "kinematic", description="'kinematic': joints set exactly; 'dynamic': velocity motors over dt"
    )
    physics_rate_hz: float = Field(240.0, gt=0, description="simulation steps per second in 'dynamic' mode")
    max_joint_torque_nm: float | None = Field(
        500.0,
        gt=0,
        description="motor force limit of every joint in 'dynamic' mode, N m (as pybullet-puma560's: a joint "
        "velocity controller that tracks its command); 'none': each joint's URDF effort limit, with which the "
        "Panda's wrist (12 N m) lags its command by up to 2 % and motion F loses the target",
    )
    visual_geometry: bool = Field(
        False,
        description="keep the URDF's visual geometry (the arm then shows in pybullet-camera images drawn with "
        "region = 'full'); by default it is dropped, so only the scene renders",
    )

    _finite = finite_fields("camera_translation_m", "camera_rotation_deg", "base_translation_m", "base_rotation_deg")

    @field_validator("urdf")
    @classmethod
    def _exists(cls, value):
        resolve_urdf(value)
        return value

    @model_validator(mode="after")
    def _consistent(self):
        _Layout(self)  # names, lengths and limits, checked at validation time
        return self


class _Layout:
    """What a config makes of its URDF: the joints used, their limits, the chain and the URDF to load."""

    def __init__(self, cfg: PybulletUrdfRobotConfig):
        self.path = path = resolve_urdf(cfg.urdf)
        self.tree, joints, links = read_urdf(path)
        self._all_joints = joints
        shipped = _shipped(cfg.urdf)
        if cfg.ee_link is not None:
            ee_link = cfg.ee_link
        elif shipped is not None:
            ee_link = shipped.ee_link
        else:
            ee_link = _leaf_link(joints, links)
        if ee_link not in links:
            raise ConfigError(f"ee_link {ee_link!r} is not a link of {path}; its links: {', '.join(links)}")
        self.ee_link = ee_link
        try:
            chain = list(UrdfChain(self.tree.getroot(), ee_link=ee_link).path)
        except ValueError as err:
            raise ConfigError(f"{path.name}: {err}") from None
        movable = [j.name for j in joints if j.movable]
        if cfg.joints is not None:
            names = list(cfg.joints)
        elif shipped is not None and cfg.ee_link is None:
            names = list(shipped.joints)
        else:
            names = [j.name for j in chain if j.movable]
        by_name = {j.name: j for j in joints}
        on_chain = {j.name for j in chain}
        for name in names:
            if name not in by_name:
                raise ConfigError(
                    f"joints: {name!r} is not a joint of {path}; its movable joints: {', '.join(movable)}"
                )
            if not by_name[name].movable:
                raise ConfigError(
                    f"joints: {name!r} is a {by_name[name].type} joint; expected a movable one of: {', '.join(movable)}"
                )
            if name not in on_chain:
                raise ConfigError(
                    f"joints: {name!r} does not move {ee_link!r} (it is not on the chain from the root to it); the "
                    f"chain's movable joints: {', '.join(j.name for j in chain if j.movable)}"
                )
        if len(set(names)) != len(names):
            raise ConfigError(f"joints: a joint is named twice in {names}")
        if not names:
            raise ConfigError(f"no movable joint moves {ee_link!r} in {path}")
        self.names = names
        self.joints = [by_name[name] for name in names]
        wide = cfg.continuous_limit_rad
        lim = []
        for j in self.joints:
            if j.type == "continuous" or (j.type == "revolute" and (math.isnan(j.lower) or math.isnan(j.upper))):
                lim.append((-wide, wide))
            elif math.isnan(j.lower) or math.isnan(j.upper) or not j.lower < j.upper:
                raise ConfigError(
                    f"{path.name}: joint {j.name!r} has limits lower={j.lower}, upper={j.upper}; expected lower < upper"
                )
            else:
                lim.append((j.lower, j.upper))
        self.limits = np.array(lim, dtype=float)
        self.velocity = np.array([j.velocity if j.velocity > 0 else math.inf for j in self.joints])
        self.effort = np.array([j.effort if j.effort > 0 else math.nan for j in self.joints])
        # the movable joints not driven stay at 0, or at the limit nearest it
        self.frozen = {}
        for j in joints:
            if j.movable and j.name not in names:
                lo = -math.inf if math.isnan(j.lower) or j.type == "continuous" else j.lower
                hi = math.inf if math.isnan(j.upper) or j.type == "continuous" else j.upper
                self.frozen[j.name] = min(max(0.0, lo), hi)
        if cfg.q_start_rad is not None:
            q_start = np.array(cfg.q_start_rad, dtype=float)
        elif shipped is not None and names == list(shipped.joints):
            q_start = np.array(shipped.q_start_rad)
        else:
            raise ConfigError(
                f"q_start_rad is required for the joints {names} of {path} (the start configuration of a run, rad); "
                f"defaults exist for the shipped arms' own joints only: {', '.join(SHIPPED_ARMS)}"
            )
        if q_start.shape != (len(names),) or not np.all(np.isfinite(q_start)):
            raise ConfigError(
                f"q_start_rad: expected {len(names)} finite values (one per joint of {names}), got {cfg.q_start_rad}"
            )
        for name, v, (lo, hi) in zip(names, q_start, self.limits):
            if not lo <= v <= hi:
                raise ConfigError(f"q_start_rad: joint {name!r} is {v:.6g}, outside its limits [{lo:.6g}, {hi:.6g}]")
        self.q_start = q_start
        self.T_ee_cam = make_transform(euler_xyz_deg(cfg.camera_rotation_deg), cfg.camera_translation_m)
        self.T_world_root = make_transform(euler_xyz_deg(cfg.base_rotation_deg), cfg.base_translation_m)
        index = {name: k for k, name in enumerate(names)}
        self.arm = UrdfArm(
            chain, np.array([index.get(j.name, -1) for j in chain], dtype=int), self.T_world_root, self.T_ee_cam,
            {j.name: self.frozen[j.name] for j in chain if j.name in self.frozen},
        )
        self._visual = cfg.visual_geometry

    def urdf_text(self) -> str:
        """The URDF to load: geometry dropped (or its meshes made absolute), unused joints fixed, camera and
        world links added."""
        tree = ET.ElementTree(ET.fromstring(ET.tostring(self.tree.getroot())))
        robot = tree.getroot()
        for link in robot.findall("link"):
            for tag in ("collision",) if self._visual else ("collision", "visual"):
                for el in link.findall(tag):
                    link.remove(el)
            if self._visual:
                for mesh in link.iter("mesh"):
                    mesh.set("filename", self._mesh_path(mesh.get("filename", "")))
        for el in robot.findall("transmission") + robot.findall("gazebo"):
            robot.remove(el)
        by_name = {el.get("name"): el for el in robot.findall("joint")}
        for name, value in self.frozen.items():
            el = by_name[name]
            joint = next(j for j in self._all_joints if j.name == name)
            el.set("type", "fixed")
            _set_origin(el, joint.T_parent_joint @ joint.motion(value))
        children = {el.find("child").get("link") for el in robot.findall("joint")}
        root = next(link.get("name") for link in robot.findall("link") if link.get("name") not in children)

        def add_link(name):
            link = ET.SubElement(robot, "link", name=name)
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(inertial, "mass", value="0.001")
            ET.SubElement(inertial, "inertia", ixx="1e-7", ixy="0", ixz="0", iyy="1e-7", iyz="0", izz="1e-7")

        def add_fixed(name, parent, child, T):
            el = ET.SubElement(robot, "joint", name=name, type="fixed")
            ET.SubElement(el, "parent", link=parent)
            ET.SubElement(el, "child", link=child)
            _set_origin(el, T)

        add_link(WORLD_LINK)
        add_fixed(f"{WORLD_LINK}_joint", WORLD_LINK, root, self.T_world_root)
        add_link(CAMERA_LINK)
        add_fixed(f"{CAMERA_LINK}_mount", self.ee_link, CAMERA_LINK, self.T_ee_cam)
        return ET.tostring(robot, encoding="unicode")

    def _mesh_path(self, filename: str) -> str:
        """A mesh file name made absolute: relative to the URDF's folder, or ``package://pkg/...`` found in a
        folder named ``pkg`` beside the URDF or above it."""
        if filename.startswith("package://"):
            pkg, _, rest = filename[len("package://"):].partition("/")
            for folder in [self.path.parent, *self.path.parents]:
                if (folder / pkg).is_dir():
                    return str(folder / pkg / rest)
                if folder.name == pkg:
                    return str(folder / rest)
            return filename
        if filename.startswith("file://"):
            filename = filename[len("file://"):]
        p = Path(filename)
        return str(p if p.is_absolute() else self.path.parent / p)


# ------------------------------------------------------------------ the robot


class PybulletUrdfRobot(JointStateRobot):
    """A URDF arm in PyBullet with an eye-in-hand camera: n joints (6 or 7, or any), velocity commanded.

    A :class:`~uvservo.interfaces.Robot` (joint angles, velocity commands of length n) and a
    :class:`~uvservo.sim.SimulatedRobot` (camera pose, IK, placing). World frame: PyBullet's; the URDF's root
    link sits at the configured base pose. Starts at ``q_start``.
    """

    Config = PybulletUrdfRobotConfig

    def __init__(self, config: PybulletUrdfRobotConfig | None = None, **params):
        super().__init__(config, **params)
        layout = _Layout(self.config)
        self._layout = layout
        self._arm = layout.arm
        self._names = tuple(layout.names)
        self._n = len(layout.names)
        self._init_joints(layout.limits, layout.q_start.copy(), self._names)
        self._velocity = layout.velocity
        self._world = world()
        self._p = self._world.p
        self._client = self._world.client
        text = layout.urdf_text()
        if self._world.robot_id is not None and getattr(self._world, "_robot_key", None) != text:
            _REPLACED.add(self._client)
        self._body = self._world.load_robot(text)
        # PyBullet's IK keeps its model of a body by body id, which the world reuses when it replaces its robot
        self._pybullet_ik_fresh = self._client not in _REPLACED
        p, body, c = self._p, self._body, self._client
        by_joint, by_link = {}, {}
        for j in range(p.getNumJoints(body, physicsClientId=c)):
            info = p.getJointInfo(body, j, physicsClientId=c)
            by_joint[info[1].decode()] = (j, info[2])
            by_link[info[12].decode()] = j
        self._joints = [by_joint[name][0] for name in self._names]
        # PyBullet's IK and Jacobian take every movable joint of the body: exactly the joints used, in its order
        movable = sorted((j for j, t in by_joint.values() if t != p.JOINT_FIXED))
        if sorted(self._joints) != movable:
            raise RuntimeError(f"the loaded body's movable joints {movable} are not the joints used {self._joints}")
        self._dof_order = np.argsort(self._joints)  # q (ours) -> PyBullet's order: q[self._dof_order]
        self._camera_link = by_link[CAMERA_LINK]
        self._ee_link_index = by_link.get(layout.ee_link, -1)
        torque = self.config.max_joint_torque_nm
        effort = layout.effort if torque is None else np.full(self._n, torque)
        self._forces = np.where(np.isfinite(effort), effort, 100.0).tolist()
        self._write(self._q)

    # ------------------------------------------------------------ properties

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The URDF names of the joints, in the order of q."""
        return self._names

    @property
    def velocity_limits(self) -> np.ndarray:
        """``(n,)`` joint speed limits from the URDF, rad/s (inf where it gives none)."""
        return self._velocity.copy()

    @property
    def T_ee_cam(self) -> np.ndarray:
        """``(4, 4)`` the camera's pose in the ``ee_link`` frame."""
        return self._arm.T_ee_cam.copy()

    @property
    def arm(self) -> UrdfArm:
        """The double-precision kinematic chain from the base to the camera."""
        return self._arm

    # ------------------------------------------------------------ PyBullet state

    def _write(self, q: np.ndarray) -> None:
        p, body, c = self._p, self._body, self._client
        for j, v in zip(self._joints, q.tolist()):
            p.resetJointState(body, j, v, 0.0, physicsClientId=c)

    def _read(self) -> np.ndarray:
        states = self._p.getJointStates(self._body, self._joints, physicsClientId=self._client)
        return np.array([s[0] for s in states])

    # ------------------------------------------------------------ motion

    def _check_speed(self, qdot: np.ndarray) -> None:
        if not self.config.enforce_velocity_limits:
            return
        bad = np.flatnonzero(np.abs(qdot) > self._velocity)
        if bad.size:
            k = int(bad[0])
            raise JointLimitError(
                f"apply_velocity: joint {k + 1} ({self._names[k]}) commanded at {qdot[k]:.6g} rad/s, beyond its "
                f"velocity limit {self._velocity[k]:.6g} rad/s from the URDF"
            )

    def reset(self, q: np.ndarray) -> None:
        """Move instantly to ``q (n,)`` radians.

        Raises ValueError for a wrong shape or non-finite values and
        :class:`~uvservo.errors.JointLimitError` outside the joint limits.
        """
        self._reset_joints(q)
        self._write(self._q)

    def apply_velocity(self, qdot: np.ndarray, dt: float) -> None:
        """Move at ``qdot (n,)`` rad/s for ``dt`` seconds.

        Raises ValueError for a wrong shape, non-finite values or a negative ``dt``, and
        :class:`~uvservo.errors.JointLimitError`, without moving, when the step would leave the joint limits or
        a joint's speed exceeds its URDF velocity limit (``enforce_velocity_limits``).
        """
        qdot, dt, q_next = self._step(qdot, dt)
        self._check_speed(qdot)
        if self.config.mode == "kinematic" or dt == 0.0:
            self._q = q_next
            self._write(self._q)
            return
        p, c, body = self._p, self._client, self._body
        steps = int(round(dt * self.config.physics_rate_hz))
        p.setTimeStep(1.0 / self.config.physics_rate_hz, physicsClientId=c)
        p.setJointMotorControlArray(
            body, self._joints, p.VELOCITY_CONTROL, targetVelocities=qdot.tolist(), forces=self._forces,
            physicsClientId=c,
        )
        for _ in range(steps):
            p.stepSimulation(physicsClientId=c)
        p.setJointMotorControlArray(
            body, self._joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * self._n, forces=self._forces,
            physicsClientId=c,
        )
        q = self._read()
        outside = np.flatnonzero((q < self._limits[:, 0]) | (q > self._limits[:, 1]))
        if outside.size:
            k = int(outside[0])
            self._write(self._q)
            raise JointLimitError(
                f"apply_velocity: joint {k + 1} ({self._names[k]}) overshot its limit in the dynamic simulation"
            )
        self._q = q
        # the next step starts from rest, as a velocity-commanded arm between steps
        self._write(self._q)

    # ------------------------------------------------------------ ground truth

    def _link_pose(self, link: int) -> np.ndarray:
        state = self._p.getLinkState(self._body, link, computeForwardKinematics=True, physicsClientId=self._client)
        R = np.array(self._p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return make_transform(R, state[4])

    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` true camera pose ``T_world_cam``: PyBullet's link state of the camera link (simulation
        ground truth, single precision)."""
        return self._link_pose(self._camera_link)

    def ee_pose(self) -> np.ndarray:
        """``(4, 4)`` true pose of the ``ee_link`` in the world (PyBullet's link state; simulation ground truth)."""
        if self._ee_link_index < 0:
            return self._arm.T_world_root @ np.eye(4)
        return self._link_pose(self._ee_link_index)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``(6, n)`` the camera's geometric Jacobian at ``q (n,)``: linear (m/rad) then angular (rad/rad)
        velocity, world frame; that of PyBullet's ``calculateJacobian`` for the camera link, computed in double
        precision from the URDF chain (:meth:`UrdfArm.jacobian`).

        PyBullet's own is not used: it keeps its model of a body by body id, and the shared world reuses the
        id when it replaces its robot, so a robot loaded later with as many links gets the earlier one's
        Jacobian.
        """
        return self._arm.jacobian(self._joint_vector(q, "q"))

    def pybullet_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``(6, n)`` PyBullet's ``calculateJacobian`` of the camera link at ``q (n,)`` (see :meth:`jacobian`
        for when it is stale)."""
        q = self._joint_vector(q, "q")
        order = self._dof_order
        zeros = [0.0] * self._n
        lin, ang = self._p.calculateJacobian(
            self._body, self._camera_link, [0.0, 0.0, 0.0], q[order].tolist(), zeros, zeros,
            physicsClientId=self._client,
        )
        J_pb = np.vstack([np.asarray(lin), np.asarray(ang)])
        J = np.empty_like(J_pb)
        J[:, order] = J_pb
        return J

    # ------------------------------------------------------------ inverse kinematics

    def inverse_kinematics(self, T_world_cam: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """Joints ``(n,)`` radians within the limits that put the camera at ``T_world_cam (4, 4)``.

        PyBullet's ``calculateInverseKinematics`` from ``q_seed (n,)`` (null space toward it), refined by
        damped least squares on :meth:`jacobian` to :data:`IK_TOLERANCE` in metres and radians of the
        double-precision forward kinematics; a redundant arm also moves in its null space toward ``q_seed``.
        When that fails, or lands on a configuration far from the seed's, the straight pose path from the
        seed's camera pose is followed in steps. In a PyBullet world that has replaced its robot, PyBullet's
        IK may hold the earlier body's model, and the refinement starts from ``q_seed`` instead. The robot's
        state is left as it was.

        Raises
        ------
        UnreachableError
            When no configuration within the joint limits reaches the pose; the message gives the smallest
            position and rotation error found.
        """
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_world_cam must be a finite array of shape (4, 4), got {T!r}")
        q_seed = np.clip(self._joint_vector(q_seed, "q_seed"), self._limits[:, 0], self._limits[:, 1])
        try:
            return self._solve(T, q_seed)
        finally:
            self._write(self._q)

    def _solve(self, T: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        T_seed = self._arm.camera_pose(q_seed)
        dist = float(np.linalg.norm(T[:3, 3] - T_seed[:3, 3]))
        angle = float(np.linalg.norm(pose_residual(T_seed, T)[3:]))
        # a solution that moves the joints much further than the pose moves the camera is another branch
        reach = 2.0 * (angle + dist / 0.3) + 0.5
        best = (math.inf, None)
        start = self._pybullet_ik(T, q_seed) if self._pybullet_ik_fresh else q_seed
        q, err = self._refine(start, T, q_seed)
        if err <= IK_TOLERANCE and float(np.abs(q - q_seed).max()) <= reach:
            return q
        best = min(best, (err, q), key=lambda b: b[0])
        steps = max(1, math.ceil(dist / 0.05), math.ceil(angle / math.radians(10.0)))
        q = q_seed
        for T_k in interpolate_poses(T_seed, T, steps + 1)[1:-1]:
            q, err = self._refine(q, T_k, q, tol=1e-6, max_iter=50)
            if err > 1e-3:  # the path leaves the reachable poses or the joint limits
                break
        q, err = self._refine(q, T, q_seed)
        if err <= IK_TOLERANCE:
            return q
        if err < best[0]:
            best = (err, q)
        e = pose_residual(self._arm.camera_pose(best[1]), T)
        raise UnreachableError(
            f"no joint configuration of {self.config.urdf} within its joint limits puts the camera at the pose "
            f"asked for: the nearest found is {np.linalg.norm(e[:3]):.3g} m and "
            f"{math.degrees(np.linalg.norm(e[3:])):.3g} deg away"
        )

    def _pybullet_ik(self, T: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """PyBullet's IK toward the camera pose ``T``, from and with its null space toward ``q_seed``."""
        from scipy.spatial.transform import Rotation

        p, order = self._p, self._dof_order
        lo, hi = self._limits[order, 0], self._limits[order, 1]
        seed = q_seed[order].tolist()
        self._write(q_seed)
        try:
            out = p.calculateInverseKinematics(
                self._body, self._camera_link, T[:3, 3].tolist(), Rotation.from_matrix(T[:3, :3]).as_quat().tolist(),
                lowerLimits=lo.tolist(), upperLimits=hi.tolist(), jointRanges=(hi - lo).tolist(), restPoses=seed,
                maxNumIterations=200, residualThreshold=1e-8, physicsClientId=self._client,
            )
        except p.error:
            # PyBullet keeps an IK solver per body id, which a robot loaded later under the same id (the shared
            # world replaces its robot) can find sized for the earlier one; the refinement starts from the seed
            return q_seed.copy()
        q = np.empty(self._n)
        q[order] = np.asarray(out[: self._n])
        if not np.all(np.isfinite(q)):
            return q_seed.copy()
        return np.clip(q, self._limits[:, 0], self._limits[:, 1])

    def _refine(self, q: np.ndarray, T: np.ndarray, q_rest: np.ndarray, tol: float = IK_TOLERANCE, max_iter: int = 100):
        """Damped least squares on the camera's Jacobian from ``q`` toward pose ``T``; a redundant arm's null space
        pulled toward ``q_rest``. A joint at a limit that the step would push past is left out of that step.
        Returns ``(q, error)``, the error the larger of metres and radians."""
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        n = self._n
        null_gain = 0.5 if n > 6 else 0.0
        q = np.clip(np.asarray(q, dtype=float), lo, hi)
        for it in range(max_iter + 1):
            e = pose_residual(self._arm.camera_pose(q), T)
            err = max(float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])))
            if it == max_iter:
                break
            J = self._arm.jacobian(q)
            pull = null_gain * (q_rest - q) if it < max_iter // 2 else np.zeros(n)
            free = np.ones(n, dtype=bool)
            for _ in range(n):
                Jf = J * free
                damping = min(1e-2, err) ** 2
                dq = -Jf.T @ np.linalg.solve(Jf @ Jf.T + damping * np.eye(6), e)
                null_step = np.zeros(n)
                if null_gain:
                    pf = pull * free
                    null_step = pf - np.linalg.pinv(Jf, rcond=1e-6) @ (Jf @ pf)
                    dq += null_step
                blocked = free & (((q <= lo) & (dq < 0.0)) | ((q >= hi) & (dq > 0.0)))
                if not blocked.any():
                    break
                free &= ~blocked
            if err <= tol and float(np.abs(null_step).max()) < 1e-7:
                break
            largest = float(np.abs(dq).max())
            if largest > 0.2:
                dq *= 0.2 / largest
            q = np.clip(q + dq, lo, hi)
        return q, err
