"""The UDP link from the runtime to a robot: say hello, read the newest sensor line, send control
lines. Joint values cross it in the robot's joint order; a mapping file (``smsl-dataset``'s
format, radians only) renames, flips and offsets the bridge's motor channels (m0..m7)."""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.udp import MAX_DATAGRAM, ProtocolError
from smsl_train.deploy.observation import RobotSensors
from smsl_train.deploy.protocol import ControlLine, SensorPacket, decode_sensor, encode_control


@dataclass
class Reading:
    packet: SensorPacket
    sensors: RobotSensors
    recv_ns: int


class JointOrder:
    """Robot joint order <-> the names on the wire, with optional sign and offset (rad) per joint."""

    def __init__(self, robot_names, wire_names=None, sign=None, offset=None):
        self.robot_names = list(robot_names)
        self.wire_names = list(wire_names or robot_names)
        n = len(self.robot_names)
        self.sign = np.ones(n) if sign is None else np.asarray(sign, np.float64)
        self.offset = np.zeros(n) if offset is None else np.asarray(offset, np.float64)
        self._index: np.ndarray | None = None
        self._names_seen: tuple[str, ...] | None = None

    @classmethod
    def from_mapping(cls, path, robot_names) -> JointOrder:
        from dataset_tools.logs.mapping import load_mapping

        m = load_mapping(path, robot_names)
        if any(j.units != "rad" for j in m.joints):
            raise InputError("a control mapping must be in rad (the bridge sends joint-side radians)", path)
        return cls(robot_names, [j.source for j in m.joints], [j.sign for j in m.joints],
                   [j.offset for j in m.joints])

    def index(self, names: list[str]) -> np.ndarray:
        """Columns of the robot's joints in a line with these names (cached per name list)."""
        key = tuple(names)
        if key != self._names_seen:
            missing = [w for w in self.wire_names if w not in names]
            if missing:
                raise InputError(f"the robot's sensor lines lack joints {missing} (they name {names})")
            self._index = np.array([names.index(w) for w in self.wire_names])
            self._names_seen = key
        return self._index

    def to_robot(self, values, names, with_offset: bool) -> np.ndarray:
        v = np.asarray(values, np.float64)[self.index(names)] * self.sign
        return v + self.offset if with_offset else v

    def to_wire_position(self, q: np.ndarray) -> list[float]:
        return ((np.asarray(q) - self.offset) * self.sign).tolist()


class RobotLink:
    """One UDP socket to a robot at ``address`` (the bridge or sim-robot's control port)."""

    def __init__(self, address: tuple[str, int], joints: JointOrder, *, bind_host: str = "0.0.0.0"):
        self.address, self.joints = address, joints
        self.text = f"udp://{address[0]}:{address[1]}"
        try:
            socket.getaddrinfo(address[0], address[1], socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise InputError(f"{self.text}: unknown host ({exc.strerror})") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if address[0] in ("127.0.0.1", "localhost") else bind_host, 0))
        self.sock.setblocking(False)
        self.seq = 0
        self.sent = {"hello": 0, "pd": 0, "damp": 0, "off": 0}
        self.bad_lines = 0
        self.last_seq: int | None = None

    def close(self) -> None:
        self.sock.close()

    def send(self, line: ControlLine) -> None:
        line.seq = self.seq
        self.seq += 1
        try:
            self.sock.sendto(encode_control(line), self.address)
        except OSError as exc:
            raise InputError(f"{self.text}: cannot send ({exc.strerror})") from None
        self.sent[line.cmd] += 1

    def hello(self) -> None:
        self.send(ControlLine("hello", 0))

    def pd(self, target: np.ndarray, kp: float, kd: float, tau_max: float) -> None:
        n = len(target)
        self.send(ControlLine("pd", 0, list(self.joints.wire_names), self.joints.to_wire_position(target),
                              [kp] * n, [kd] * n, tau_max))

    def damp(self, kd: float) -> None:
        self.send(ControlLine("damp", 0, damping=kd))

    def _reading(self, packet: SensorPacket, recv_ns: int) -> Reading:
        s = packet.sample
        j = self.joints
        vel = j.to_robot(s.velocity, s.name, False) if s.velocity is not None else np.zeros(len(j.robot_names))
        quat = np.asarray(s.quat_xyzw if s.quat_xyzw is not None else (0.0, 0.0, 0.0, 1.0), np.float64)
        gyro = np.asarray(packet.gyro if packet.gyro is not None else (0.0, 0.0, 0.0), np.float64)
        sensors = RobotSensors(j.to_robot(s.position, s.name, True), vel, quat, gyro, packet.base_height)
        return Reading(packet, sensors, recv_ns)

    def newest(self, wait_s: float = 0.0) -> Reading | None:
        """The newest sensor line that arrived since the last call (newer seq than any seen), or
        None; with ``wait_s`` > 0, waits up to that long for the first one."""
        best: SensorPacket | None = None
        recv_ns = 0
        deadline = time.monotonic() + wait_s
        while True:
            try:
                data, _ = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                remaining = deadline - time.monotonic()
                if best is not None or remaining <= 0:
                    break
                import select

                select.select([self.sock], [], [], remaining)
                continue
            except ConnectionRefusedError:  # ICMP port unreachable from an earlier send
                continue
            for line in data.split(b"\n"):
                if not line.strip():
                    continue
                try:
                    p = decode_sensor(line)
                except ProtocolError:
                    self.bad_lines += 1
                    continue
                if self.last_seq is None or p.sample.seq > self.last_seq:
                    self.last_seq = p.sample.seq
                    best, recv_ns = p, time.time_ns()
        return None if best is None else self._reading(best, recv_ns)

    def connect(self, timeout_s: float = 1.0) -> Reading:
        """Hello until the first sensor line arrives; no line in ``timeout_s``: an input error."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.hello()
            r = self.newest(wait_s=min(0.1, max(deadline - time.monotonic(), 0.0)))
            if r is not None:
                return r
        raise InputError(f"{self.text}: no sensor line within {timeout_s:g} s (is the bridge or sim-robot "
                         f"running in control mode there?)")
