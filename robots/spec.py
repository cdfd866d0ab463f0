"""RobotSpec: a robot's facts (joint order, limits, gains) read from ``robots/<name>.toml``."""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robots.assets import resolve_file
from robots.errors import RobotDescriptionError

if TYPE_CHECKING:
    import mujoco
    import pinocchio

DESCRIPTION_DIR = Path(__file__).parent


@dataclass(frozen=True)
class JointLimits:
    """Per-joint position limits in robot joint order, rad."""

    lower: np.ndarray  # (n,)
    upper: np.ndarray  # (n,)

    def contains(self, q: np.ndarray) -> np.ndarray:
        """Boolean mask of ``q`` (..., n) inside the limits."""
        return (q >= self.lower) & (q <= self.upper)


@dataclass(frozen=True)
class ControlConfig:
    kp: float  # N m/rad
    kd: float  # N m s/rad
    action_scale: float  # PD target = default_pose + action_scale * action
    sim_dt: float  # s
    substeps: int  # physics steps per policy step

    @property
    def policy_dt(self) -> float:
        return self.sim_dt * self.substeps


@dataclass(frozen=True)
class ContactConfig:
    foot_solref: tuple[float, float]
    foot_solimp: tuple[float, float, float]
    friction: float


@dataclass(frozen=True)
class RobotSpec:
    """A robot's description: where its URDF is and the facts the project uses about it."""

    name: str
    description_file: Path
    urdf_path: Path
    mesh_dir: Path
    base_link: str
    joint_names: tuple[str, ...]
    foot_frames: tuple[str, ...]
    foot_radius: float
    leg_names: tuple[str, ...]  # one per foot frame, e.g. "FL"; the leg's joints are <leg>_HFE, <leg>_KFE
    knee_branch: tuple[int, ...]  # per leg (foot frame order): sign of KFE chosen by the leg IK (+1 or -1)
    default_pose: np.ndarray  # (n,) rad
    joint_limits: JointLimits  # training: simulator range and PD target range
    validation_limits: JointLimits  # what an expert clip may contain
    velocity_limit: float  # rad/s, same for every joint
    torque_limit: float  # N m, same for every joint
    armature: float  # kg m^2
    control: ControlConfig
    contact: ContactConfig
    expected_mass: float  # kg
    standing_height: float  # m

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @cached_property
    def urdf_text(self) -> str:
        return self.urdf_path.read_text()

    @cached_property
    def urdf_sha256(self) -> str:
        return hashlib.sha256(self.urdf_path.read_bytes()).hexdigest()

    def pinocchio_model(self) -> pinocchio.Model:
        """Pinocchio model with a free-flyer root (q = [x y z qx qy qz qw, joints])."""
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
        names = tuple(model.names[2:])  # 0 = universe, 1 = root_joint
        if names != self.joint_names:
            raise RobotDescriptionError(
                f"{self.description_file.name}: joint order {list(self.joint_names)} "
                f"differs from the URDF's {list(names)}"
            )
        return model

    def mujoco_model(self, terrain: str = "flat", visual: bool = True) -> mujoco.MjModel:
        """Compiled MuJoCo model: free base, floor, sphere feet, PD actuators, sensors (cached)."""
        from robots.mjcf import compiled_model

        return compiled_model(self, terrain=terrain, visual=visual)


def available() -> list[str]:
    """Names of the robots described in this package."""
    return sorted(p.stem for p in DESCRIPTION_DIR.glob("*.toml"))


def load(name: str, description_file: Path | str | None = None) -> RobotSpec:
    """Load a robot by name (``robots/<name>.toml``) or from an explicit description file."""
    path = Path(description_file) if description_file else DESCRIPTION_DIR / f"{name}.toml"
    if not path.is_file():
        raise RobotDescriptionError(
            f"no description for robot '{name}': {path} not found (known: {', '.join(available())})"
        )
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RobotDescriptionError(f"{path.name}: not valid TOML ({exc})") from None
    return _parse(raw, path)


def _get(raw: dict[str, Any], dotted: str, path: Path) -> Any:
    node: Any = raw
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise RobotDescriptionError(f"{path.name}: missing key '{dotted}'")
        node = node[key]
    return node


def _limits(raw: dict[str, Any], section: str, joint_names: tuple[str, ...], path: Path) -> JointLimits:
    """Limits given per joint kind (suffix after the last '_', e.g. HFE) or per joint name."""
    table = _get(raw, section, path)
    lower, upper = [], []
    for joint in joint_names:
        kind = joint.rsplit("_", 1)[-1]
        pair = table.get(joint, table.get(kind))
        if pair is None:
            raise RobotDescriptionError(f"{path.name}: missing key '{section}.{kind}' (for joint {joint})")
        lo, hi = (float(v) for v in pair)
        if not lo < hi:
            raise RobotDescriptionError(f"{path.name}: '{section}.{kind}' lower {lo} is not below upper {hi}")
        lower.append(lo)
        upper.append(hi)
    return JointLimits(np.array(lower), np.array(upper))


def _legs(
    raw: dict[str, Any], joint_names: tuple[str, ...], default_pose: np.ndarray, path: Path
) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """Leg names and knee branches (a leg's joints are <leg>_HFE and <leg>_KFE); the default pose
    must bend every knee to its declared branch (the branch's source)."""
    names = tuple(str(n) for n in _get(raw, "legs.names", path))
    branch = tuple(_get(raw, "legs.knee_branch", path))
    feet = tuple(_get(raw, "feet.frames", path))
    if len(names) != len(feet) or len(branch) != len(feet):
        raise RobotDescriptionError(
            f"{path.name}: legs.names and legs.knee_branch need one entry per foot frame ({len(feet)})"
        )
    for leg, sign in zip(names, branch, strict=True):
        if sign not in (1, -1):
            raise RobotDescriptionError(f"{path.name}: legs.knee_branch for {leg} must be +1 or -1, got {sign!r}")
        if f"{leg}_KFE" not in joint_names:
            continue  # a joint-name mismatch is the models' to report (pinocchio_model, mujoco_model)
        kfe = default_pose[joint_names.index(f"{leg}_KFE")]
        if np.sign(kfe) != sign:
            raise RobotDescriptionError(
                f"{path.name}: legs.knee_branch {sign:+d} for {leg} disagrees with the default pose's KFE {kfe:+.3f} rad"
            )
    return names, tuple(int(s) for s in branch)


def _parse(raw: dict[str, Any], path: Path) -> RobotSpec:
    package = _get(raw, "urdf.package", path)
    urdf_path = resolve_file(package, _get(raw, "urdf.path", path), "URDF")
    mesh_dir = resolve_file(package, _get(raw, "urdf.meshdir", path), "mesh directory")
    joint_names = tuple(_get(raw, "joints.names", path))
    default_pose = np.asarray(_get(raw, "joints.default_pose", path), dtype=float)
    if default_pose.shape != (len(joint_names),):
        raise RobotDescriptionError(
            f"{path.name}: joints.default_pose has {default_pose.size} values for {len(joint_names)} joints"
        )
    leg_names, knee_branch = _legs(raw, joint_names, default_pose, path)
    training = _limits(raw, "limits.training", joint_names, path)
    validation = _limits(raw, "limits.validation", joint_names, path)
    if np.any(validation.lower < training.lower) or np.any(validation.upper > training.upper):
        raise RobotDescriptionError(f"{path.name}: validation limits must lie inside the training limits")
    if not np.all(training.contains(default_pose)):
        raise RobotDescriptionError(f"{path.name}: joints.default_pose lies outside limits.training")
    return RobotSpec(
        name=_get(raw, "name", path),
        description_file=path,
        urdf_path=urdf_path,
        mesh_dir=mesh_dir,
        base_link=_get(raw, "urdf.base_link", path),
        joint_names=joint_names,
        foot_frames=tuple(_get(raw, "feet.frames", path)),
        foot_radius=float(_get(raw, "feet.radius", path)),
        leg_names=leg_names,
        knee_branch=knee_branch,
        default_pose=default_pose,
        joint_limits=training,
        validation_limits=validation,
        velocity_limit=float(_get(raw, "joints.velocity_limit", path)),
        torque_limit=float(_get(raw, "joints.torque_limit", path)),
        armature=float(_get(raw, "joints.armature", path)),
        control=ControlConfig(
            kp=float(_get(raw, "control.kp", path)),
            kd=float(_get(raw, "control.kd", path)),
            action_scale=float(_get(raw, "control.action_scale", path)),
            sim_dt=float(_get(raw, "control.sim_dt", path)),
            substeps=int(_get(raw, "control.substeps", path)),
        ),
        contact=ContactConfig(
            foot_solref=tuple(float(v) for v in _get(raw, "contact.foot_solref", path)),
            foot_solimp=tuple(float(v) for v in _get(raw, "contact.foot_solimp", path)),
            friction=float(_get(raw, "contact.friction", path)),
        ),
        expected_mass=float(_get(raw, "body.expected_mass", path)),
        standing_height=float(_get(raw, "body.standing_height", path)),
    )
