"""``smsl-train sim-robot``: the training model in MuJoCo behind the bridge's control protocol,
on 127.0.0.1 only, with the sim-to-real gaps one wants to test: latency, sensor noise, IMU bias,
ground friction, added base mass, packet loss.

It behaves like the bridge in control mode: motors off until the first "pd" or "damp" line; a
"pd" line sets the PD targets, gains and torque limit (clamped to the robot's); its own watchdog
damps when no line arrives for ``watchdog_s``; one sensor line per physics step (200 Hz) goes to
the address of the last control line. Latency delays each control line's effect by that much
simulated time (the sum of both directions of a real link).

``lockstep``: the simulated clock. The robot advances one control period per control line it
gets and answers with one sensor line (a "hello" while the motors are off advances nothing), so
the runtime's simulated clock (``DeployConfig.sim_clock``) runs it faster than real time.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch

import robots
from dataset_tools.files import InputError
from dataset_tools.logs.udp import LOOPBACK, MAX_DATAGRAM, ProtocolError, Sample
from smsl_train.deploy.protocol import ControlLine, SensorPacket, decode_control, encode_sensor
from smsl_train.env.backend import TerrainHeight, build_env_model, link_contact_layout

FALL_GROUPS = ("base", "upper_legs", "lower_legs")  # the training episode's terminating links


@dataclass(frozen=True)
class SimRobotConfig:
    port: int = 9871  # 0: any free port (tests)
    lockstep: bool = False
    latency_s: float = 0.0  # s, 0-0.04 (quantised to the physics step, 5 ms)
    joint_pos_noise: float = 0.0  # rad, uniform +-
    joint_vel_noise: float = 0.0  # rad/s, uniform +-
    gyro_noise: float = 0.0  # rad/s, uniform +-
    imu_bias_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, constant orientation error
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, constant
    friction: float | None = None  # ground sliding friction (the model's: robots/<robot>.toml)
    added_mass: float = 0.0  # kg on the base
    packet_loss: float = 0.0  # probability that a sensor line or a control line is lost
    watchdog_s: float = 0.1  # the robot's own watchdog (s without a control line in "pd" -> damping)
    damping_kd: float = 0.2  # N m s/rad of its watchdog's damping
    seed: int = 0
    robot: str = "solo8"
    terrain: str = "flat"
    send_truth_height: bool = True  # send "base_height" (a simulator's privilege; off: the runtime estimates)

    def check(self) -> None:
        if not 0 <= self.latency_s <= 0.04:
            raise InputError(f"--latency-ms {self.latency_s * 1e3:g}: must lie in 0-40 ms")
        if not 0 <= self.packet_loss < 1:
            raise InputError(f"--packet-loss {self.packet_loss:g}: must lie in [0, 1)")
        if min(self.joint_pos_noise, self.joint_vel_noise, self.gyro_noise, self.watchdog_s) < 0:
            raise InputError("noise levels and --watchdog-ms must not be negative")


@dataclass
class Truth:
    """Ground truth per control period (lockstep) or per sensor line, for sweeps and tests."""

    t: list = field(default_factory=list)  # s, simulated
    forward_velocity: list = field(default_factory=list)  # m/s along the heading (env.state's v_t)
    pitch: list = field(default_factory=list)
    fell: list = field(default_factory=list)  # a terminating link touches the ground
    touching: list = field(default_factory=list)  # the link groups (FALL_GROUPS) that touch it
    mode: list = field(default_factory=list)


class SimRobot:
    def __init__(self, cfg: SimRobotConfig = SimRobotConfig(), qpos=None, qvel=None):
        cfg.check()
        self.cfg = cfg
        self.robot = robots.load(cfg.robot)
        self.model = build_env_model(self.robot, cfg.terrain)
        m = self.model
        self.data = mujoco.MjData(m)
        self.n = self.robot.num_joints
        self.names = list(self.robot.joint_names)
        self.substeps = self.robot.control.substeps
        self.sim_dt = float(m.opt.timestep)
        self.base = m.body(self.robot.base_link).id
        ground = m.geom("ground").id
        if cfg.friction is not None:
            m.geom_friction[ground, 0] = cfg.friction
        if cfg.added_mass:
            m.body_mass[self.base] += cfg.added_mass
            mujoco.mj_setConst(m, self.data)
        self.terrain = TerrainHeight(m, ground, torch.device("cpu"))
        names, groups = link_contact_layout(m, self.robot)  # every terminating link, by group
        self.group_adr = {g: [int(m.sensor_adr[m.sensor(f"{names[i]}_contact").id]) for i in groups[g]]
                          for g in FALL_GROUPS}
        self.rng = np.random.default_rng(cfg.seed)
        r, p, y = cfg.imu_bias_rpy
        self.imu_bias = np.zeros(4)
        mujoco.mju_euler2Quat(self.imu_bias, np.array([r, p, y]), "XYZ")
        self.torque_limit = self.robot.torque_limit
        self.reset(qpos, qvel)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((LOOPBACK, cfg.port))
        except OSError as exc:
            self.sock.close()
            raise InputError(f"cannot listen on udp://{LOOPBACK}:{cfg.port} ({exc.strerror})") from None
        self.address = self.sock.getsockname()
        self.peer = None
        self.muted = False  # tests: stop sending sensor lines (the watchdog's trigger)
        self.received = {"hello": 0, "pd": 0, "damp": 0, "off": 0}
        self.first_received = {}  # cmd -> sensor seq at which the first such line arrived
        self.truth = Truth()
        # Tests: period index -> action on this robot, run in its own thread after that period
        # (lockstep), e.g. mute it or tilt its base.
        self.at_period: dict[int, Callable[[SimRobot], None]] = {}
        self.seq = 0
        self.ack: int | None = None
        self._stop = threading.Event()

    # --- state ---
    def reset(self, qpos=None, qvel=None) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        if qpos is not None:
            d.qpos[:] = qpos
        if qvel is not None:
            d.qvel[:] = qvel
        d.ctrl[:] = d.qpos[7:]
        self.mode = "off"
        self._set_gains(np.zeros(self.n), np.zeros(self.n), 0.0)
        self.pending: deque[tuple[float, ControlLine]] = deque()
        self.last_line_time = d.time
        mujoco.mj_forward(m, d)

    def tilt_base(self, roll: float) -> None:
        """Tests: turn the base about its forward axis by ``roll`` rad (a fall, as the IMU sees it)."""
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, np.array([1.0, 0.0, 0.0]), roll)
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, self.data.qpos[3:7].copy(), q)
        self.data.qpos[3:7] = out
        mujoco.mj_forward(self.model, self.data)

    def _set_gains(self, kp, kd, tau_max) -> None:
        m = self.model
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -np.asarray(kp)
        m.actuator_biasprm[:, 2] = -np.asarray(kd)
        tau = min(float(tau_max), self.torque_limit)
        m.actuator_forcerange[:] = [-tau, tau]

    def _apply(self, line: ControlLine) -> None:
        if line.cmd == "pd":
            if line.name != self.names:
                order = [line.name.index(n) for n in self.names] if set(line.name) == set(self.names) else None
                if order is None:
                    return  # names that are not this robot's: ignored, as the bridge ignores them
                line.position = [line.position[i] for i in order]
                line.kp = [line.kp[i] for i in order]
                line.kd = [line.kd[i] for i in order]
            self._set_gains(line.kp, line.kd, line.tau_max)
            self.data.ctrl[:] = line.position
            self.mode = "pd"
        elif line.cmd == "damp":
            self._set_gains(np.zeros(self.n), np.full(self.n, line.damping), self.torque_limit)
            self.mode = "damp"
        elif line.cmd == "off":
            self._set_gains(np.zeros(self.n), np.zeros(self.n), 0.0)
            self.mode = "off"
            self.peer = None
        self.ack = line.seq

    def physics_step(self) -> None:
        d = self.data
        while self.pending and self.pending[0][0] <= d.time + 1e-9:
            self._apply(self.pending.popleft()[1])
        if self.mode == "pd" and d.time - self.last_line_time > self.cfg.watchdog_s + 1e-9:
            self._set_gains(np.zeros(self.n), np.full(self.n, self.cfg.damping_kd), self.torque_limit)
            self.mode = "damp"
        mujoco.mj_step(self.model, d)

    # --- sensor lines ---
    def packet(self) -> SensorPacket:
        d, cfg, rng = self.data, self.cfg, self.rng
        pos = d.qpos[7:].copy()
        vel = d.qvel[6:].copy()
        gyro = d.qvel[3:6].copy() + np.asarray(cfg.gyro_bias)
        if cfg.joint_pos_noise:
            pos += rng.uniform(-cfg.joint_pos_noise, cfg.joint_pos_noise, self.n)
        if cfg.joint_vel_noise:
            vel += rng.uniform(-cfg.joint_vel_noise, cfg.joint_vel_noise, self.n)
        if cfg.gyro_noise:
            gyro += rng.uniform(-cfg.gyro_noise, cfg.gyro_noise, 3)
        quat = d.qpos[3:7].copy()
        if any(cfg.imu_bias_rpy):
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, quat, self.imu_bias)
            quat = out
        height = None
        if cfg.send_truth_height:
            ground = float(self.terrain(torch.tensor(d.qpos[None, :2], dtype=torch.float32))[0])
            height = float(d.qpos[2]) - ground
        sample = Sample(self.seq, int(round(d.time * 1e9)), self.names, pos.tolist(),
                        [quat[1], quat[2], quat[3], quat[0]], vel.tolist())
        self.seq += 1
        return SensorPacket(sample, gyro.tolist(), height, self.mode, self.ack)

    def send_sensors(self) -> None:
        if self.peer is None:
            return
        p = self.packet()
        if self.muted or (self.cfg.packet_loss and self.rng.random() < self.cfg.packet_loss):
            return
        try:
            self.sock.sendto(encode_sensor(p), self.peer)
        except OSError:
            pass

    def record_truth(self) -> None:
        d = self.data
        y = d.xmat[self.base].reshape(3, 3)[:, 1]
        x = d.xmat[self.base].reshape(3, 3)[:, 0]
        z = d.xmat[self.base].reshape(3, 3)[:, 2]
        heading = np.array([y[1], -y[0]])
        heading /= max(np.linalg.norm(heading), 1e-6)
        tr = self.truth
        tr.t.append(float(d.time))
        tr.forward_velocity.append(float(d.qvel[:2] @ heading))
        tr.pitch.append(math.atan2(x[2], z[2]))
        touching = tuple(g for g, adr in self.group_adr.items() if any(d.sensordata[a] > 0 for a in adr))
        tr.touching.append(touching)
        tr.fell.append(bool(touching))
        tr.mode.append(self.mode)

    # --- the UDP side ---
    def _receive(self, block_s: float) -> list[ControlLine]:
        if block_s > 0:
            self.sock.settimeout(block_s)
        else:
            self.sock.setblocking(False)
        lines = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, TimeoutError, InterruptedError):
                break
            self.sock.setblocking(False)
            for raw in data.split(b"\n"):
                if not raw.strip():
                    continue
                try:
                    line = decode_control(raw)
                except ProtocolError:
                    continue
                if self.cfg.packet_loss and line.cmd != "hello" and self.rng.random() < self.cfg.packet_loss:
                    continue
                self.peer = addr
                self.received[line.cmd] += 1
                self.first_received.setdefault(line.cmd, self.seq)
                lines.append(line)
        return lines

    def _queue(self, lines: list[ControlLine]) -> None:
        now = self.data.time
        for line in lines:
            if line.cmd != "hello":
                self.last_line_time = now
                self.pending.append((now + self.cfg.latency_s, line))

    def serve(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Run until ``stop`` is set, ``duration_s`` of wall time passes, or close()."""
        stop = stop or self._stop
        t0 = time.monotonic()

        def done():
            return stop.is_set() or self._stop.is_set() or (duration_s is not None
                                                            and time.monotonic() - t0 >= duration_s)

        try:
            if self.cfg.lockstep:
                self._serve_lockstep(done)
            else:
                self._serve_realtime(done)
        finally:
            self.sock.close()

    def _serve_lockstep(self, done) -> None:
        while not done():
            lines = self._receive(0.05)
            if not lines:
                continue
            steps = any(ln.cmd != "hello" for ln in lines) or self.mode != "off"
            self._queue(lines)
            if steps:
                for _ in range(self.substeps):
                    self.physics_step()
                self.record_truth()
                action = self.at_period.get(len(self.truth.t) - 1)
                if action is not None:
                    action(self)
            self.send_sensors()

    def _serve_realtime(self, done) -> None:
        start = time.monotonic()
        k = 0
        while not done():
            self._queue(self._receive(0))
            self.physics_step()
            k += 1
            if k % self.substeps == 0:
                self.record_truth()
            self.send_sensors()
            time.sleep(max(0.0, start + k * self.sim_dt - time.monotonic()))

    def close(self) -> None:
        self._stop.set()


def start_in_thread(cfg: SimRobotConfig, qpos=None, qvel=None) -> tuple[SimRobot, threading.Thread]:
    """A sim robot serving from a daemon thread (tests, sweeps); stop it with ``sim.close()``."""
    sim = SimRobot(cfg, qpos, qvel)
    thread = threading.Thread(target=sim.serve, daemon=True, name="sim-robot")
    thread.start()
    return sim, thread
