"""Build the MuJoCo model of a robot from its URDF with ``mujoco.MjSpec``, and cache it on disk.

What the URDF does not say and the simulator needs is added here, from the robot's spec:
a free base joint, a floor (or rough terrain), sphere feet that carry the foot contacts,
primitive collision shapes for the base and leg links (cheap and enough to detect a fall),
position actuators at the configured PD gains and torque limit, armature, joint ranges from
the training limits, an IMU site and foot touch sensors. URDF meshes stay as visual geoms.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from robots.errors import RobotDescriptionError
from robots.spec import RobotSpec

TERRAINS = ("flat", "rough")

# Collision filtering: robot geoms collide with the ground only, never with each other.
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 0, 1
_GROUND_CONTYPE, _GROUND_CONAFFINITY = 1, 0
_VISUAL_GROUP, _COLLISION_GROUP = 1, 3

UPPER_LEG_RADIUS = 0.016  # m, capsule around the upper leg link (visual mesh is ~0.03 m wide)
LOWER_LEG_RADIUS = 0.010  # m, capsule around the shin, stops short of the foot sphere
ROUGH_SIZE = 10.0  # m, side of the square rough-terrain patch
ROUGH_HEIGHT = 0.05  # m, peak-to-peak height of the rough terrain
ROUGH_CELLS = 200  # height samples per side (5 cm cells)
ROUGH_SEED = 0  # fixed: the terrain is part of the model, hence of the cache key


def cache_dir() -> Path:
    """Directory for compiled models: ``$SMSL_CACHE_DIR`` or ``~/.cache/smsl``."""
    root = os.environ.get("SMSL_CACHE_DIR") or Path.home() / ".cache" / "smsl"
    return Path(root) / "mujoco"


def compiled_model(robot: RobotSpec, terrain: str = "flat", visual: bool = True) -> mujoco.MjModel:
    """The compiled model, loaded from the disk cache when its inputs are unchanged."""
    if terrain not in TERRAINS:
        raise ValueError(f"unknown terrain '{terrain}' (known: {', '.join(TERRAINS)})")
    key = _cache_key(robot, terrain, visual)
    path = cache_dir() / f"{robot.name}-{terrain}-{'vis' if visual else 'novis'}-{key[:16]}.mjb"
    if path.is_file():
        try:
            return mujoco.MjModel.from_binary_path(str(path))
        except Exception:  # a damaged cache entry is rebuilt, never trusted
            path.unlink(missing_ok=True)
    model = build_spec(robot, terrain=terrain, visual=visual).compile()
    _save_atomically(model, path)
    return model


def _cache_key(robot: RobotSpec, terrain: str, visual: bool) -> str:
    h = hashlib.sha256()
    for part in (
        robot.urdf_path.read_bytes(),
        robot.description_file.read_bytes(),
        Path(__file__).read_bytes(),
        mujoco.__version__.encode(),
        terrain.encode(),
        str(visual).encode(),
    ):
        h.update(hashlib.sha256(part).digest())
    for mesh in sorted(robot.mesh_dir.glob("*")):
        h.update(mesh.name.encode() + str(mesh.stat().st_size).encode())
    return h.hexdigest()


def _save_atomically(model: mujoco.MjModel, path: Path) -> None:
    """Write the cache entry through a temporary beside it. Any failure (an unwritable folder, a
    full disk, mj_saveModel's own error) only costs the compile time next run: the temporary is
    removed and nothing is raised."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        os.close(fd)
        mujoco.mj_saveModel(model, tmp, None)
        os.replace(tmp, path)
    except Exception:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def build_spec(robot: RobotSpec, terrain: str = "flat", visual: bool = True) -> mujoco.MjSpec:
    """The uncompiled model; callers may edit it further before ``compile()``."""
    compiler = (
        f'<mujoco><compiler meshdir="{robot.mesh_dir}" strippath="true" '
        f'fusestatic="false" discardvisual="false" balanceinertia="false"/></mujoco>'
    )
    urdf = robot.urdf_text
    start = urdf.find("<robot")  # the compiler element goes right after the opening tag
    if start < 0:
        raise RobotDescriptionError(f"{robot.urdf_path.name}: no <robot> element")
    close = urdf.index(">", start) + 1
    try:
        spec = mujoco.MjSpec.from_string(urdf[:close] + compiler + urdf[close:])
    except Exception as exc:
        raise RobotDescriptionError(f"{robot.urdf_path.name}: MuJoCo cannot read it ({exc})".replace("\n", " ")) from None

    spec.modelname = robot.name
    _set_options(spec, robot)
    base = spec.body(robot.base_link)
    if base is None:
        raise RobotDescriptionError(f"{robot.urdf_path.name}: no base link '{robot.base_link}'")
    base.add_freejoint(name="root")
    base.add_site(name="imu", pos=[0, 0, 0], size=[0.01, 0, 0])

    for geom in list(spec.geoms):
        if visual:
            geom.contype, geom.conaffinity, geom.group = 0, 0, _VISUAL_GROUP
        else:
            spec.delete(geom)
    _add_base_collision(spec, robot, base)
    _add_leg_collisions(spec, robot)
    _configure_joints_and_actuators(spec, robot)
    _add_sensors(spec, robot)
    _add_ground(spec, robot, terrain)
    _add_scene(spec)
    spec.add_key(
        name="stand",
        qpos=[0, 0, robot.standing_height, 1, 0, 0, 0, *robot.default_pose],
        ctrl=list(robot.default_pose),
    )
    return spec


def _set_options(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    spec.option.timestep = robot.control.sim_dt
    # Position actuators equal a hand-written PD only with the explicit Euler integrator.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL


def _obj_extent(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of an OBJ mesh's vertices."""
    verts = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    if not verts:
        raise RobotDescriptionError(f"{path.name}: mesh has no vertices")
    v = np.asarray(verts, dtype=float)
    return v.min(axis=0), v.max(axis=0)


def _add_base_collision(spec: mujoco.MjSpec, robot: RobotSpec, base) -> None:
    mesh = robot.mesh_dir / "solo_body.obj"
    lo, hi = _obj_extent(mesh) if mesh.is_file() else (np.array([-0.2, -0.1, -0.025]), np.array([0.2, 0.1, 0.025]))
    base.add_geom(
        name="base_collision",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=(lo + hi) / 2,
        size=(hi - lo) / 2,
        contype=_ROBOT_CONTYPE,
        conaffinity=_ROBOT_CONAFFINITY,
        group=_COLLISION_GROUP,
        rgba=[0.3, 0.3, 0.8, 0.4],
        mass=0,
    )


def _child_body(body):
    children = list(body.bodies)
    if len(children) != 1:
        raise RobotDescriptionError(f"link '{body.name}' should have exactly one child link, has {len(children)}")
    return children[0]


def _add_leg_collisions(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    """Capsules on the upper and lower leg of each foot's chain, and the foot sphere."""
    c = robot.contact
    for foot_name in robot.foot_frames:
        foot = spec.body(foot_name)
        if foot is None:
            raise RobotDescriptionError(f"{robot.urdf_path.name}: no foot link '{foot_name}'")
        lower = foot.parent
        upper = lower.parent
        knee = np.asarray(lower.pos, dtype=float)
        ankle = np.asarray(foot.pos, dtype=float)
        upper.add_geom(
            name=f"{upper.name}_collision",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, knee[1], 0, *knee],
            size=[UPPER_LEG_RADIUS, 0, 0],
            contype=_ROBOT_CONTYPE, conaffinity=_ROBOT_CONAFFINITY, group=_COLLISION_GROUP,
            rgba=[0.3, 0.8, 0.3, 0.4], mass=0,
        )
        shin_end = ankle * (1 - 2.5 * robot.foot_radius / np.linalg.norm(ankle))
        lower.add_geom(
            name=f"{lower.name}_collision",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, 0, 0, *shin_end],
            size=[LOWER_LEG_RADIUS, 0, 0],
            contype=_ROBOT_CONTYPE, conaffinity=_ROBOT_CONAFFINITY, group=_COLLISION_GROUP,
            rgba=[0.8, 0.8, 0.3, 0.4], mass=0,
        )
        foot.add_geom(
            name=f"{foot_name}_sphere",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[robot.foot_radius, 0, 0],
            contype=_ROBOT_CONTYPE, conaffinity=_ROBOT_CONAFFINITY, group=_COLLISION_GROUP,
            solref=list(c.foot_solref), solimp=[*c.foot_solimp, 0.5, 2.0], friction=[c.friction, 0.005, 0.0001],
            condim=3, rgba=[0.8, 0.3, 0.3, 1], mass=0,
        )
        foot.add_site(name=foot_name, size=[1.5 * robot.foot_radius, 0, 0], group=_COLLISION_GROUP)


def _configure_joints_and_actuators(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    lim = robot.joint_limits
    ctl = robot.control
    for i, name in enumerate(robot.joint_names):
        joint = spec.joint(name)
        if joint is None:
            raise RobotDescriptionError(f"{robot.urdf_path.name}: no joint '{name}' (from {robot.description_file.name})")
        joint.range = [lim.lower[i], lim.upper[i]]
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.armature = robot.armature
        joint.actfrcrange = [-robot.torque_limit, robot.torque_limit]
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=ctl.kp, kv=ctl.kd)
        act.ctrlrange = [lim.lower[i], lim.upper[i]]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-robot.torque_limit, robot.torque_limit]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _add_sensors(spec: mujoco.MjSpec, robot: RobotSpec) -> None:
    site = mujoco.mjtObj.mjOBJ_SITE
    for name, kind in (
        ("imu_quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
        ("imu_gyro", mujoco.mjtSensor.mjSENS_GYRO),
        ("imu_acc", mujoco.mjtSensor.mjSENS_ACCELEROMETER),
        ("imu_linvel", mujoco.mjtSensor.mjSENS_VELOCIMETER),
    ):
        spec.add_sensor(name=name, type=kind, objtype=site, objname="imu")
    for foot in robot.foot_frames:
        spec.add_sensor(name=f"{foot}_touch", type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=site, objname=foot)


def _add_ground(spec: mujoco.MjSpec, robot: RobotSpec, terrain: str) -> None:
    tex = spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4], rgb2=[0.3, 0.4, 0.5], width=256, height=256,
    )
    mat = spec.add_material(name="ground", texrepeat=[8, 8], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    common = dict(
        name="ground", contype=_GROUND_CONTYPE, conaffinity=_GROUND_CONAFFINITY, material="ground",
        friction=[robot.contact.friction, 0.005, 0.0001], condim=3,
    )
    if terrain == "flat":
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **common)
        return
    heights = rough_heights(ROUGH_CELLS, ROUGH_SEED)
    spec.add_hfield(
        name="terrain", nrow=ROUGH_CELLS, ncol=ROUGH_CELLS,
        size=[ROUGH_SIZE / 2, ROUGH_SIZE / 2, ROUGH_HEIGHT, 0.1], userdata=heights.ravel().tolist(),
    )
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=[0, 0, 0], **common)


def rough_heights(cells: int, seed: int) -> np.ndarray:
    """Smoothed uniform noise in [0, 1], (cells, cells); terrain height = value x ROUGH_HEIGHT."""
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0.0, 1.0, (cells, cells))
    kernel = np.ones(3) / 3  # 3-cell box blur along each axis: 15 cm bumps
    for axis in (0, 1):
        noise = np.apply_along_axis(lambda r: np.convolve(r, kernel, mode="same"), axis, noise)
    noise -= noise.min()
    return noise / noise.max()


def _add_scene(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(name="sun", pos=[0, 0, 3], dir=[0, 0, -1], castshadow=True, diffuse=[0.8, 0.8, 0.8])
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
