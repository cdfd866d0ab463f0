"""The physics behind the environment: a narrow interface and its CPU implementation.

Everything above this module (observations, rewards, terminations, resets) is batched torch
code that talks to the physics only through :class:`PhysicsBackend`: write PD targets, step,
write the state of a subset of simulations, recompute their derived quantities, and read state
arrays. A GPU backend (MuJoCo Warp) can implement the same interface later.

:class:`MujocoBatchBackend` runs N copies of the Solo8 model with ``mujoco.batch.Batch`` on a
C thread pool; its state arrays are torch views of the batch's live numpy arrays (no copies).

Timing of derived quantities (decided for speed, as mj_step itself does): joint and base state
(``qpos``, ``qvel``) are those after the last substep; quantities MuJoCo derives (foot site
positions, touch and contact sensors) are computed at the start of the last substep, i.e. they
are at most one physics step (5 ms) old. Making them current would cost a fifth forward pass
per policy step (measured: -12% throughput), the state-of-the-art envs (gymnasium, dm_control)
read sensors the same way after mj_step.
"""

from __future__ import annotations

import os
import warnings
from typing import Protocol

import mujoco
import mujoco.batch
import numpy as np
import torch

from robots.mjcf import build_spec
from robots.spec import RobotSpec

RESET_TIME = 1.0  # s, simulation time written at every reset (see set_state)

# Link groups whose ground contact the terminations can watch (config: TerminationConfig).
LINK_GROUPS = ("base", "upper_legs", "lower_legs")


def build_env_model(robot: RobotSpec, terrain: str) -> mujoco.MjModel:
    """The robot's training model (no visual meshes) plus one contact sensor per collision geom.

    Each sensor ``<geom>_contact`` counts the geom's contacts with the ground ("found", capped at
    1), which the terminations read; the robot model itself is left unchanged in ``robots/``.
    """
    spec = build_spec(robot, terrain=terrain, visual=False)
    for geom in list(spec.geoms):
        if geom.name.endswith("_collision"):
            sensor = spec.add_sensor(
                name=geom.name.removesuffix("_collision") + "_contact",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=geom.name,
                reftype=mujoco.mjtObj.mjOBJ_GEOM,
                refname="ground",
            )
            sensor.intprm = [1, 0, 1]  # data = found; no reduction; at most 1 contact
    return spec.compile()



def set_robot_fields(backend, robot: RobotSpec, num_envs: int, terrain: str, model: mujoco.MjModel | None) -> None:
    """The fields of the PhysicsBackend protocol that come from the robot and the model, the same
    for every backend: the compiled model (built here unless given), sizes, substeps, foot radius."""
    backend.robot = robot
    backend.model = model if model is not None else build_env_model(robot, terrain)
    backend.num_envs = num_envs
    backend.num_joints = robot.num_joints
    backend.substeps = robot.control.substeps
    backend.foot_radius = robot.foot_radius


def link_contact_layout(m, robot) -> tuple[list[str], dict[str, list[int]]]:
    """The bodies whose ground contact the env reads (each leg's upper and lower link, then the
    base) and, per LINK_GROUPS group, their indices in that list: the same for every backend,
    since they all compile the model of robots.mjcf."""
    names, groups = [], {g: [] for g in LINK_GROUPS}
    for foot in robot.foot_frames:  # foot body -> shin (lower leg) -> upper leg, as robots.mjcf
        lower = int(m.body_parentid[m.body(foot).id])
        upper = int(m.body_parentid[lower])
        for group, body in (("upper_legs", upper), ("lower_legs", lower)):
            groups[group].append(len(names))
            names.append(m.body(body).name)
    groups["base"].append(len(names))
    names.append("base")
    return names, groups

class PhysicsBackend(Protocol):
    """What the environment needs from a simulator. Tensors are (N, ...) on ``device``."""

    num_envs: int
    num_joints: int
    device: torch.device
    foot_radius: float
    link_contact_groups: dict[str, list[int]]  # group name -> columns of link_contacts

    @property
    def qpos(self) -> torch.Tensor: ...  # (N, 7 + n): base pos (m), quat wxyz, joint pos (rad)
    @property
    def qvel(self) -> torch.Tensor: ...  # (N, 6 + n): base lin vel world (m/s), ang vel body (rad/s), joint vel
    @property
    def foot_pos(self) -> torch.Tensor: ...  # (N, 4, 3) m, foot frame positions, world
    @property
    def foot_force(self) -> torch.Tensor: ...  # (N, 4) N, normal contact force per foot
    @property
    def link_contacts(self) -> torch.Tensor: ...  # (N, k) >0 where a collision geom touches the ground

    def set_targets(self, targets: torch.Tensor) -> None: ...  # (N, n) rad, PD position targets
    def step(self) -> torch.Tensor: ...  # one policy step (all substeps); (N,) bool: simulation failed
    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None: ...
    def forward(self, ids: torch.Tensor, positions_only: bool = False) -> None: ...  # derived quantities of ids
    def ground_height(self, xy: torch.Tensor) -> torch.Tensor: ...  # (..., 2) m -> (...) m
    def terrain_half_size(self) -> float | None: ...  # m, None for an unbounded plane


class TerrainHeight:
    """Ground height under world xy points, as MuJoCo's collision sees it (flat plane or hfield).

    A MuJoCo height field is two triangles per cell, split along the diagonal from (row, col) to
    (row+1, col+1); heights are linear on each triangle (checked against mj_ray in the tests).
    """

    def __init__(self, model: mujoco.MjModel, ground_geom: int, device: torch.device):
        self.device = device
        self.hfield = None
        if model.geom_type[ground_geom] == mujoco.mjtGeom.mjGEOM_HFIELD:
            hid = int(model.geom_dataid[ground_geom])
            nrow, ncol = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
            adr = int(model.hfield_adr[hid])
            data = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol)
            sx, sy, sz, _ = model.hfield_size[hid]
            self.hfield = torch.as_tensor(data * sz, dtype=torch.float32, device=device)  # (nrow, ncol) m
            self.size = (float(sx), float(sy))
            self.origin = torch.as_tensor(model.geom_pos[ground_geom], dtype=torch.float32, device=device)
            self.shape = (nrow, ncol)
        else:
            self.plane_z = float(model.geom_pos[ground_geom][2])

    @property
    def half_size(self) -> float | None:
        return None if self.hfield is None else min(self.size)

    def __call__(self, xy: torch.Tensor) -> torch.Tensor:
        if self.hfield is None:
            return torch.full(xy.shape[:-1], self.plane_z, dtype=torch.float32, device=xy.device)
        nrow, ncol = self.shape
        sx, sy = self.size
        local = xy.float() - self.origin[:2]
        u = ((local[..., 0] + sx) / (2 * sx) * (ncol - 1)).clamp(0, ncol - 1 - 1e-6)  # column coordinate
        v = ((local[..., 1] + sy) / (2 * sy) * (nrow - 1)).clamp(0, nrow - 1 - 1e-6)  # row coordinate
        c, r = u.floor().long(), v.floor().long()
        fu, fv = u - c, v - r
        h = self.hfield
        h00, h01, h10, h11 = h[r, c], h[r, c + 1], h[r + 1, c], h[r + 1, c + 1]
        lower = h00 + fu * (h01 - h00) + fv * (h11 - h01)  # triangle (0,0)-(0,1)-(1,1): fu >= fv
        upper = h00 + fv * (h10 - h00) + fu * (h11 - h10)  # triangle (0,0)-(1,0)-(1,1)
        return torch.where(fu >= fv, lower, upper) + self.origin[2]


def _torch_view(array: np.ndarray) -> torch.Tensor:
    """A torch tensor sharing the memory of one of the batch's arrays (read-only ones included)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "non-writable array": we only read those
        return torch.from_numpy(array)


class MujocoBatchBackend:
    """N Solo8 simulations stepped by ``mujoco.batch.Batch`` on ``nthread`` C threads (CPU)."""

    def __init__(
        self,
        robot: RobotSpec,
        num_envs: int,
        terrain: str = "flat",
        nthread: int = 0,
        model: mujoco.MjModel | None = None,
    ):
        set_robot_fields(self, robot, num_envs, terrain, model)
        self.device = torch.device("cpu")
        self.nthread = nthread or os.cpu_count() or 1
        self.batch = mujoco.batch.Batch(self.model, nsim=num_envs, nthread=self.nthread)
        m = self.model
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._time = self.batch.bind("time")  # (N,) s
        self._policy_dt = self.substeps * float(self.model.opt.timestep)
        self._site_xpos = self.batch.bind("site_xpos")
        self._sensordata = self.batch.bind("sensordata")
        self._qpos_t, self._qvel_t = _torch_view(self._qpos), _torch_view(self._qvel)
        self._ctrl_t = _torch_view(self._ctrl)
        self._site_xpos_t, self._sensordata_t = _torch_view(self._site_xpos), _torch_view(self._sensordata)

        self.foot_site_ids = torch.tensor([m.site(f).id for f in robot.foot_frames])
        self.touch_adr = torch.tensor([int(m.sensor_adr[m.sensor(f"{f}_touch").id]) for f in robot.foot_frames])
        names, groups = link_contact_layout(m, robot)
        self.link_contact_names = names
        self.link_contact_groups = groups
        self.contact_adr = torch.tensor([int(m.sensor_adr[m.sensor(f"{n}_contact").id]) for n in names])
        self.ground_geom = m.geom("ground").id
        self.terrain = TerrainHeight(m, self.ground_geom, self.device)
        self.base_body = m.body(robot.base_link).id
        self._nominal_base_mass = float(m.body_mass[self.base_body])
        self._nominal_gain = m.actuator_gainprm[:, 0].copy()
        self._nominal_bias = m.actuator_biasprm[:, :3].copy()
        self.batch.reset(keyframe=np.full(num_envs, m.key("stand").id))

    # --- state arrays (live views; float64) ---
    @property
    def qpos(self) -> torch.Tensor:
        return self._qpos_t

    @property
    def qvel(self) -> torch.Tensor:
        return self._qvel_t

    @property
    def foot_pos(self) -> torch.Tensor:
        return self._site_xpos_t[:, self.foot_site_ids]

    @property
    def foot_force(self) -> torch.Tensor:
        return self._sensordata_t[:, self.touch_adr]

    @property
    def link_contacts(self) -> torch.Tensor:
        return self._sensordata_t[:, self.contact_adr]

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        return self.terrain(xy)

    def terrain_half_size(self) -> float | None:
        return self.terrain.half_size

    # --- stepping and resets ---
    def set_targets(self, targets: torch.Tensor) -> None:
        self._ctrl_t.copy_(targets)

    def step(self) -> torch.Tensor:
        """All substeps. A simulation fails when MuJoCo raises for it (it keeps its state) or when
        mj_step met a NaN/huge value and reset it to the model's defaults, which shows as a
        simulation time that did not advance by the full policy step."""
        start = self._time.copy()
        failed = torch.zeros(self.num_envs, dtype=torch.bool)
        try:
            self.batch.step(nstep=self.substeps)
        except mujoco.batch.SimulationError as exc:  # those simulations kept their previous state
            failed[torch.as_tensor(np.asarray(exc.ids), dtype=torch.long)] = True
        advanced = self._time - start
        failed |= torch.from_numpy(np.abs(advanced - self._policy_dt) > 1e-9)
        return failed

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        idx = ids.cpu().numpy()
        self.batch.reset(idx, stage=mujoco.mjtStage.mjSTAGE_NONE)  # clears warm starts, time, forces
        self._qpos[idx] = qpos.cpu().double().numpy()
        self._qvel[idx] = qvel.cpu().double().numpy()
        self._ctrl[idx] = self._qpos[idx, 7:]
        # The clock of a fresh episode starts at 1 s, not 0: mj_step's reset of an unstable
        # simulation sets it to 0, which step() then detects even in an episode's first step.
        self._time[idx] = RESET_TIME

    def forward(self, ids: torch.Tensor, positions_only: bool = False) -> None:
        stage = mujoco.mjtStage.mjSTAGE_POS if positions_only else mujoco.mjtStage.mjSTAGE_ACC
        self.batch.forward(ids.cpu().numpy(), stage=stage)

    def add_base_velocity(self, ids: torch.Tensor, dv: torch.Tensor) -> None:
        """Push: add a world-frame linear velocity (n, 3) m/s to the bases of ids."""
        self._qvel_t[ids, :3] += dv.double()

    # --- per-simulation model parameters (domain randomisation) ---
    def set_ground_friction(self, ids: torch.Tensor, friction: torch.Tensor) -> None:
        values = self.batch.expand("geom_friction")
        values[ids.cpu().numpy(), self.ground_geom, 0] = friction.cpu().double().numpy()

    def set_added_base_mass(self, ids: torch.Tensor, added: torch.Tensor) -> None:
        idx = ids.cpu().numpy()
        masses = self.batch.expand("body_mass")
        masses[idx, self.base_body] = self._nominal_base_mass + added.cpu().double().numpy()
        self.batch.set_const(idx)  # subtree masses and the other derived constants follow

    def set_pd_scale(self, ids: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor) -> None:
        """Position actuator: force = gain * ctrl + bias1 * q + bias2 * qdot (gain = kp = -bias1, bias2 = -kd)."""
        idx = ids.cpu().numpy()
        kp = kp_scale.cpu().double().numpy()[:, None]
        kd = kd_scale.cpu().double().numpy()[:, None]
        gain, bias = self.batch.expand("actuator_gainprm"), self.batch.expand("actuator_biasprm")
        gain[idx, :, 0] = self._nominal_gain * kp
        bias[idx, :, 1] = self._nominal_bias[:, 1] * kp
        bias[idx, :, 2] = self._nominal_bias[:, 2] * kd
