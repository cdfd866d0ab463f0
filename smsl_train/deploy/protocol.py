"""The control protocol between the runtime and a robot (the master-board bridge in control mode,
or ``sim-robot``), beside the recording protocol of ``dataset_tools.logs.udp``.

Robot -> runtime: one sensor line per sample, a valid line of the recording protocol (so
``smsl-dataset record`` can listen to a robot in control mode too) with optional fields:

    "velocity": [...]      joint velocities rad/s, the order of "name"
    "gyro": [x, y, z]      IMU angular velocity, base frame, rad/s
    "base_height": h       m above the ground (only a simulator knows it; see observation.py)
    "mode": "off"|"pd"|"damp"   what the robot's motors are doing now
    "ack": N               seq of the last control line the robot applied

Runtime -> robot: one control line per datagram, JSON + "\\n", "v" = CONTROL_VERSION:

    {"v": 1, "cmd": "hello", "seq": N}                       stream sensor lines to my address
    {"v": 1, "cmd": "pd", "seq": N, "name": [...], "position": [...], "kp": [...], "kd": [...],
     "tau_max": 2.5}                                         PD targets, rad, N m/rad, N m s/rad, N m
    {"v": 1, "cmd": "damp", "seq": N, "kd": 0.5}             torque = -kd * joint velocity
    {"v": 1, "cmd": "off", "seq": N}                         zero torque, stop streaming

The robot keeps its own watchdog: no control line for ``watchdog_s`` after a "pd" -> "damp".
The bridge carries its own copy of this encoding (it imports nothing from smsl); the tests
check the two against each other.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from dataset_tools.logs.udp import ProtocolError, Sample, decode_line, encode_sample, finite_floats

CONTROL_VERSION = 1
COMMANDS = ("hello", "pd", "damp", "off")
MODES = ("off", "pd", "damp")


@dataclass
class SensorPacket:
    """One sensor line: the recording protocol's sample and the control fields."""

    sample: Sample
    gyro: list[float] | None = None
    base_height: float | None = None
    mode: str | None = None
    ack: int | None = None


@dataclass
class ControlLine:
    cmd: str
    seq: int
    name: list[str] = field(default_factory=list)
    position: list[float] = field(default_factory=list)
    kp: list[float] = field(default_factory=list)
    kd: list[float] = field(default_factory=list)
    tau_max: float | None = None
    damping: float | None = None  # "kd" of a "damp" line


def encode_sensor(p: SensorPacket) -> bytes:
    line = encode_sample(p.sample)
    extra = {}
    if p.gyro is not None:
        extra["gyro"] = [float(x) for x in p.gyro]
    if p.base_height is not None:
        extra["base_height"] = float(p.base_height)
    if p.mode is not None:
        extra["mode"] = p.mode
    if p.ack is not None:
        extra["ack"] = int(p.ack)
    if not extra:
        return line
    # The sample's JSON object is extended in place: '{"v":1,...}' + ',"gyro":[...]}'.
    tail = json.dumps(extra, separators=(",", ":"), allow_nan=False)
    return line[:-2] + b"," + tail[1:].encode() + b"\n"


def decode_sensor(line: bytes | str) -> SensorPacket:
    sample = decode_line(line)
    obj = json.loads(line)
    gyro = finite_floats(obj, "gyro", 3) if obj.get("gyro") is not None else None
    height = obj.get("base_height")
    if height is not None and (isinstance(height, bool) or not isinstance(height, int | float)
                               or not math.isfinite(height)):
        raise ProtocolError(f"'base_height' must be a finite number, got {height!r}")
    mode = obj.get("mode")
    if mode is not None and mode not in MODES:
        raise ProtocolError(f"'mode' must be one of {MODES}, got {mode!r}")
    ack = obj.get("ack")
    if ack is not None and (isinstance(ack, bool) or not isinstance(ack, int)):
        raise ProtocolError(f"'ack' must be an integer, got {ack!r}")
    return SensorPacket(sample, gyro, None if height is None else float(height), mode, ack)


def encode_control(c: ControlLine) -> bytes:
    if c.cmd not in COMMANDS:
        raise ValueError(f"unknown control command {c.cmd!r}")
    obj: dict = {"v": CONTROL_VERSION, "cmd": c.cmd, "seq": int(c.seq)}
    if c.cmd == "pd":
        n = len(c.name)
        if not (len(c.position) == len(c.kp) == len(c.kd) == n) or c.tau_max is None:
            raise ValueError("a pd line needs name, position, kp, kd of one length and tau_max")
        obj.update(name=list(c.name), position=[float(x) for x in c.position], kp=[float(x) for x in c.kp],
                   kd=[float(x) for x in c.kd], tau_max=float(c.tau_max))
    elif c.cmd == "damp":
        obj["kd"] = float(c.damping)
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode()


def decode_control(line: bytes | str) -> ControlLine:
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not JSON ({exc})") from None
    if not isinstance(obj, dict) or obj.get("v") != CONTROL_VERSION:
        raise ProtocolError(f"control protocol version {obj.get('v') if isinstance(obj, dict) else None!r}, "
                            f"expected {CONTROL_VERSION}")
    cmd, seq = obj.get("cmd"), obj.get("seq")
    if cmd not in COMMANDS:
        raise ProtocolError(f"'cmd' must be one of {COMMANDS}, got {cmd!r}")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise ProtocolError(f"'seq' must be a non-negative integer, got {seq!r}")
    out = ControlLine(cmd, seq)
    if cmd == "pd":
        names = obj.get("name")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise ProtocolError("'name' must be a non-empty list of joint names")
        n = len(names)
        out.name = names
        out.position, out.kp, out.kd = (finite_floats(obj, k, n) for k in ("position", "kp", "kd"))
        tau = obj.get("tau_max")
        if isinstance(tau, bool) or not isinstance(tau, int | float) or not math.isfinite(tau) or tau < 0:
            raise ProtocolError(f"'tau_max' must be a non-negative number, got {tau!r}")
        out.tau_max = float(tau)
    elif cmd == "damp":
        kd = obj.get("kd")
        if isinstance(kd, bool) or not isinstance(kd, int | float) or not math.isfinite(kd) or kd < 0:
            raise ProtocolError(f"'kd' must be a non-negative number, got {kd!r}")
        out.damping = float(kd)
    return out
