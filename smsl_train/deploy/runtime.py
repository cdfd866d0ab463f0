"""``smsl-train deploy``: the 50 Hz loop from an exported policy to a robot over UDP.

Each cycle: the newest sensor line -> safety checks (watchdog, tilt) -> the observation (the env's
code, ``observation.py``) -> ONNX Runtime -> safety (clip, rate limit, joint limits) -> one control
line (PD targets with the training gains, or damping) -> one log record. Before the policy, a
start-up ramp from the measured pose to the default pose; after a stop, damping.

Clocks: the real clock sleeps to each 20 ms deadline and reads what arrived. The simulated clock
(``sim_clock``, for a ``sim-robot --lockstep`` that advances one control period per control line)
waits for the reply to each line instead, so a run takes as long as its computation, not its
simulated time: tests and sweeps run faster than real time.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import robots
from dataset_tools.files import InputError
from smsl_train.deploy.link import Reading, RobotLink
from smsl_train.deploy.observation import BaseHeightEstimator, ObservationBuilder, tilt
from smsl_train.deploy.runlog import RunLog
from smsl_train.deploy.safety import Safety, SafetyConfig
from smsl_train.env.config import QUADRUPED, ObservationScales
from smsl_train.env.observations import policy_layout


@dataclass(frozen=True)
class DeployConfig:
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    dry_run: bool = False  # run the policy and log, send no targets (hello lines keep the sensors coming)
    sim_clock: bool = False  # see the module docstring
    # Simulated clock: wall seconds to wait for a reply before a cycle counts as missed. A lockstep
    # sim answers every line, so this is a hang timeout: long enough that a loaded machine's thread
    # delays (0.2 s was passed on a 2-core machine) do not change a run's result.
    sim_wait_s: float = 2.0
    connect_timeout_s: float = 1.0  # no sensor line in this long after hello: the address is unreachable
    max_cycles: int | None = None  # stop (with damping) after this many cycles


@dataclass
class ExportedPolicy:
    path: Path
    metadata: dict
    session: object  # onnxruntime.InferenceSession
    input_name: str

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: obs})[0][0]


def load_policy(path: str | Path) -> tuple[ExportedPolicy, robots.RobotSpec]:
    """The ONNX policy and its metadata file (policy.json beside it), checked against the robot
    they name and the env's observation layout. Any mismatch is an input error."""
    import onnx
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
        raise InputError("no such policy file", path)
    meta_path = path.with_name("policy.json")
    if not meta_path.is_file():
        raise InputError("the policy's metadata file policy.json is missing beside it (smsl-train export writes "
                         "it)", path)
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable metadata file ({exc})", meta_path) from None
    for key in ("robot", "joint_names", "default_pose", "action_scale", "action_clip", "policy_dt",
                "observation_dim", "observation_layout", "skills"):
        if key not in meta:
            raise InputError(f"metadata lacks '{key}'", meta_path)
    try:
        model = onnx.load(str(path))
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnx raises several types for a file that is not a model
        raise InputError(f"not a readable ONNX model ({type(exc).__name__})", path) from None
    robot = robots.load(meta["robot"])
    if list(meta["joint_names"]) != list(robot.joint_names):
        raise InputError(f"the policy's joint order {meta['joint_names']} differs from the robot's "
                         f"{list(robot.joint_names)}", meta_path)
    embedded = {p.key: p.value for p in model.metadata_props}.get("smsl.metadata")
    if embedded is not None and json.loads(embedded) != meta:
        raise InputError("policy.json differs from the metadata inside the ONNX file (from another export?)",
                         meta_path)
    names = [c["name"] for c in meta["observation_layout"]]
    layout = policy_layout("base_ang_vel" in names, "gait_clock" in names)
    expected = [(n, s) for n, s in layout]
    got = [(c["name"], c["stop"] - c["start"]) for c in meta["observation_layout"]]
    dim = sum(s for _, s in layout)
    if ("gait_clock" in names) != (float(meta.get("gait_clock_hz", 0.0)) > 0):
        raise InputError("the policy's observation has a gait clock column but no gait_clock_hz > 0, or the "
                         "other way round", meta_path)
    if meta.get("gait_clock_restarts_at_switch") and "gait_clock" not in names:
        raise InputError("the policy's gait clock restarts at a switch, but its observation has no gait clock",
                         meta_path)
    if got != expected or meta["observation_dim"] != dim:
        raise InputError(f"the policy's observation layout {got} is not this env's {expected}", meta_path)
    inp = session.get_inputs()[0]
    width = inp.shape[-1] if inp.shape else None
    if width != dim:
        raise InputError(f"the ONNX model takes observations of size {width}, the robot's are {dim}", path)
    out_width = session.get_outputs()[0].shape[-1]
    if out_width != robot.num_joints:
        raise InputError(f"the ONNX model gives {out_width} actions for {robot.num_joints} joints", path)
    if abs(meta["policy_dt"] - robot.control.policy_dt) > 1e-12 or meta["action_scale"] != robot.control.action_scale:
        raise InputError("the policy's control period or action scale differs from the robot's", meta_path)
    return ExportedPolicy(path, meta, session, inp.name), robot


def observation_scales(meta: dict) -> ObservationScales:
    """The scales the policy was trained with, from its metadata's layout."""
    by_name = {c["name"]: c["scale"] for c in meta["observation_layout"]}
    base = ObservationScales()
    return ObservationScales(base_height=by_name["base_height"], joint_pos=by_name["joint_pos"],
                             joint_vel=by_name["joint_vel"],
                             base_ang_vel=by_name.get("base_ang_vel", base.base_ang_vel))


@dataclass
class DeploySummary:
    cycles: int = 0
    modes: dict = field(default_factory=dict)  # mode -> cycles
    damping_reason: str | None = None
    first_damp_cycle: int | None = None
    missed_cycles: int = 0
    rate_limited_cycles: int = 0
    sent: dict = field(default_factory=dict)
    cycle_ms: list = field(default_factory=list)  # compute time of each cycle (observation + policy + send)

    def line(self) -> str:
        modes = ", ".join(f"{k} {v}" for k, v in self.modes.items())
        extra = f"; damping: {self.damping_reason}" if self.damping_reason else ""
        return f"deploy: {self.cycles} cycles ({modes}), {self.missed_cycles} without a sensor line{extra}"


class Runtime:
    def __init__(self, policy: ExportedPolicy, robot: robots.RobotSpec, link: RobotLink, commands,
                 cfg: DeployConfig = DeployConfig(), log_path: str | Path | None = None):
        self.policy, self.robot, self.link, self.commands, self.cfg = policy, robot, link, commands, cfg
        meta = policy.metadata
        self.dt = float(meta["policy_dt"])
        self.default_pose = np.asarray(meta["default_pose"], np.float64)
        lim = robot.joint_limits
        self.safety = Safety(cfg.safety, self.default_pose, lim.lower, lim.upper, float(meta["action_scale"]),
                             float(meta["action_clip"]), self.dt)
        names = [c["name"] for c in meta["observation_layout"]]
        self.builder = ObservationBuilder(self.default_pose, observation_scales(meta), "base_ang_vel" in names,
                                          len(meta["skills"]), BaseHeightEstimator(robot),
                                          float(meta.get("gait_clock_hz", 0.0)))
        # the env's EnvConfig.gait_clock_restarts_at_switch: the clock restarts when the skill changes
        self.clock_restarts_at_switch = bool(meta.get("gait_clock_restarts_at_switch", False))
        self.kp, self.kd, self.tau_max = robot.control.kp, robot.control.kd, robot.torque_limit
        self.log_path = None if log_path is None else Path(log_path)
        if self.log_path is not None and self.log_path.exists():
            raise InputError("output exists: deploy does not overwrite a log", self.log_path)
        self.stop_requested: str | None = None
        self.on_cycle = None  # test hook: called with (cycle, record) after each cycle

    def request_stop(self, reason: str = "stop requested") -> None:
        if self.stop_requested is None:
            self.stop_requested = reason

    def _signals(self):
        if threading.current_thread() is not threading.main_thread():
            return None
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

        def handler(signum, frame):
            self.request_stop(signal.Signals(signum).name)

        for s in previous:
            signal.signal(s, handler)
        return previous

    def _mode(self, t: float, stopping: bool) -> str:
        """This cycle's mode: damping wins over everything, then a dry run, the start-up ramp, the policy."""
        if self.safety.damping or stopping:
            return "damp"
        if self.cfg.dry_run:
            return "dry-run"
        return "startup" if t < self.cfg.safety.startup_s else "policy"

    def _send(self, mode: str, target: np.ndarray | None) -> None:
        """One packet per cycle: a dry run sends only keep-alives, so the robot never gets a target."""
        if mode == "damp" and not self.cfg.dry_run:
            self.link.damp(self.cfg.safety.damping_kd)
        elif mode in ("damp", "dry-run"):
            self.link.hello()
        else:
            self.link.pd(target, self.kp, self.kd, self.tau_max)

    def run(self) -> DeploySummary:
        """Connect (before any target), then the loop until the command source ends, a stop, or
        max_cycles; every stop ends with stop_damping_s of damping lines (none in a dry run)."""
        cfg, safety, link = self.cfg, self.safety, self.link
        first = link.connect(cfg.connect_timeout_s)  # raises before any target is sent
        log = None if self.log_path is None else RunLog(self.log_path, link.text, self.robot.joint_names)
        previous_handlers = self._signals()
        summary = DeploySummary()
        start_pose = first.sensors.joint_pos.copy()
        latest: Reading = first
        last_action = np.zeros(self.robot.num_joints)
        skill, velocity = QUADRUPED, 0.0  # until the command source says otherwise
        stop_cycles = max(1, round(cfg.safety.stop_damping_s / self.dt))
        stopping_since: int | None = None
        # the gait clock's zero: the first cycle the policy acts, or (clock_restarts_at_switch) the
        # last cycle since then whose skill command differs from the cycle before's
        policy_since: int | None = None
        clock_skill = skill
        t_start = time.monotonic()
        k = 0
        try:
            while True:
                t = k * self.dt
                w0 = time.perf_counter()
                reading = first if k == 0 else link.newest(wait_s=cfg.sim_wait_s if cfg.sim_clock else 0.0)
                # Compute time: on the real clock from the socket read on; on the simulated clock from
                # the reply's arrival (the wait for it is the simulator's time, logged as "wait").
                c0 = time.perf_counter() if cfg.sim_clock else w0
                safety.sensor_cycle(reading is not None)
                if reading is None:
                    summary.missed_cycles += 1
                else:
                    latest = reading
                s = latest.sensors
                pitch, roll = tilt(s.quat_xyzw)
                if reading is not None:
                    safety.check_tilt(pitch, roll)
                    if reading.packet.mode == "damp" and not cfg.dry_run and stopping_since is None:
                        safety.damp("the robot is damping (its own watchdog or limits)")
                command = self.commands.poll(t)
                if command is None:
                    self.request_stop("command source ended")
                else:
                    skill, velocity = command
                if cfg.max_cycles is not None and k >= cfg.max_cycles:
                    self.request_stop("max cycles")
                if self.stop_requested is not None and stopping_since is None:
                    stopping_since = k
                mode = self._mode(t, stopping=stopping_since is not None)
                if policy_since is None and mode in ("policy", "dry-run"):
                    policy_since = k
                elif policy_since is not None and self.clock_restarts_at_switch and skill != clock_skill:
                    policy_since = k
                clock_skill = skill
                clock_s = 0.0 if policy_since is None else (k - policy_since) * self.dt
                obs = self.builder(s, last_action, skill, velocity, clock_s)
                c1 = time.perf_counter()
                raw = self.policy(obs)
                c2 = time.perf_counter()
                action, target, limited = np.zeros_like(last_action), None, False
                if mode in ("policy", "dry-run"):
                    action, limited = safety.action(raw, last_action)
                    target = safety.target(action)
                    last_action = action
                elif mode == "startup":
                    target = safety.startup_target(start_pose, t)
                self._send(mode, target)
                if mode == "damp" and summary.first_damp_cycle is None:
                    summary.first_damp_cycle = k
                c3 = time.perf_counter()
                summary.cycles += 1
                summary.modes[mode] = summary.modes.get(mode, 0) + 1
                summary.rate_limited_cycles += limited
                summary.cycle_ms.append((c3 - c0) * 1e3)
                record = {
                    "cycle": k, "t": t, "mode": mode,
                    "reason": safety.damping_reason or (self.stop_requested if stopping_since is not None else None),
                    "sensor_seq": latest.packet.sample.seq, "fresh": reading is not None,
                    "sensor_age_ms": (time.time_ns() - latest.recv_ns) / 1e6,
                    "observation": obs[0].tolist(), "action_raw": np.asarray(raw, np.float64).tolist(),
                    "action": action.tolist(), "target": None if target is None else target.tolist(),
                    "rate_limited": limited, "command": {"skill": int(skill), "velocity": float(velocity)},
                    "timing_ms": {"observation": (c1 - c0) * 1e3, "policy": (c2 - c1) * 1e3,
                                  "send": (c3 - c2) * 1e3, "cycle": (c3 - c0) * 1e3,
                                  "wait": (c0 - w0) * 1e3},
                    "pitch": pitch, "roll": roll,
                }
                if log is not None:
                    smp = latest.packet.sample
                    log.sensors(smp.seq, smp.t_ns, s.joint_pos, s.joint_vel, s.quat_xyzw, smp.t_ns)
                    log.cycle(smp.t_ns, record)
                if self.on_cycle is not None:
                    self.on_cycle(k, record)
                k += 1
                if stopping_since is not None and k - stopping_since >= stop_cycles:
                    break
                if not cfg.sim_clock:
                    time.sleep(max(0.0, t_start + k * self.dt - time.monotonic()))
        finally:
            if previous_handlers is not None:
                for sig, h in previous_handlers.items():
                    signal.signal(sig, h)
            if log is not None:
                log.close()
        summary.damping_reason = safety.damping_reason
        summary.sent = dict(link.sent)
        return summary
