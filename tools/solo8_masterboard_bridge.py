#!/usr/bin/env python3
"""Solo8 encoders and IMU -> smsl's UDP protocol, through the ODRI master-board SDK, motors off.

Standalone on purpose: it imports nothing from smsl, so it runs in its own environment (e.g. on
the robot's computer), because the SDK (PyPI ``master-board``, module
``libmaster_board_sdk_pywrap``) pins ``cmeel-boost < 1.83`` and cannot share one with ``pin`` 4.x:

    python -m venv ~/mb && ~/mb/bin/pip install master-board
    sudo ~/mb/bin/python solo8_masterboard_bridge.py --interface enp3s0 --udp 192.168.1.10:9870
    # on the smsl machine:  smsl-dataset record -o raw.mcap --source udp://0.0.0.0:9870

The master board talks raw Ethernet frames, hence root (or CAP_NET_RAW). Every cycle the bridge
parses the sensor packet, sends zero current to every motor (so the robot can be moved by hand)
and streams one line per sample:

    {"v": 1, "seq": N, "t_ns": ..., "name": ["m0", ..., "m7"], "position": [...], "quat_xyzw": [...]}

Positions are joint-side angles in rad (motor angle / gear ratio) in master-board motor order,
relative to where each motor was at power-on until its encoder index is found; the smsl mapping
file (``tools/solo8_masterboard_mapping.toml``) assigns motors to joints, signs and offsets. The
orientation is the IMU's attitude (roll, pitch, yaw) as a quaternion. ``--fake`` streams a
generated motion instead of opening the board, to test the network path without hardware.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import sys
import time

PROTOCOL_VERSION = 1
N_MOTORS = 8  # Solo8: 4 motor drivers x 2 motors
GEAR_RATIO = 9.0  # Solo8 actuator module gear ratio (ODRI): joint angle = motor angle / 9
MOTOR_NAMES = tuple(f"m{i}" for i in range(N_MOTORS))


# ---------------------------------------------------------------- packet logic (tested without hardware)


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> list[float]:
    """x y z w of the rotation yaw about z, then pitch about y, then roll about x (ROS convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]


def make_line(seq: int, t_ns: int, names, positions, quat_xyzw=None) -> bytes:
    """One sample of the protocol: a JSON object and a newline (floats in shortest round-trip form)."""
    if len(names) != len(positions):
        raise ValueError(f"{len(names)} names but {len(positions)} positions")
    values = [float(p) for p in positions]
    if not all(math.isfinite(v) for v in values):
        raise ValueError("positions must be finite")
    obj = {"v": PROTOCOL_VERSION, "seq": int(seq), "t_ns": int(t_ns), "name": list(names), "position": values}
    if quat_xyzw is not None:
        obj["quat_xyzw"] = [float(q) for q in quat_xyzw]
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode()


def read_sample(board, gear_ratio: float = GEAR_RATIO, n_motors: int = N_MOTORS):
    """(joint-side positions rad, quaternion x y z w, index found per motor) from a parsed board."""
    positions = [board.GetMotor(i).GetPosition() / gear_ratio for i in range(n_motors)]
    found = [bool(board.GetMotor(i).HasIndexBeenDetected()) for i in range(n_motors)]
    quat = quat_from_rpy(board.imu_data_attitude(0), board.imu_data_attitude(1), board.imu_data_attitude(2))
    return positions, quat, found


def motors_off(board, n_motors: int = N_MOTORS) -> None:
    """Zero current on every motor: the joints are free to move by hand."""
    for i in range(n_motors):
        board.GetMotor(i).SetCurrentReference(0.0)


class Bridge:
    """One cycle: parse sensors, motors off, send the sample; counts what it sent."""

    def __init__(self, board, sock, address, *, gear_ratio=GEAR_RATIO, clock_ns=time.time_ns):
        self.board, self.sock, self.address = board, sock, address
        self.gear_ratio, self.clock_ns = gear_ratio, clock_ns
        self.seq = 0

    def step(self) -> bytes:
        self.board.ParseSensorData()
        motors_off(self.board)
        self.board.SendCommand()
        positions, quat, _ = read_sample(self.board, self.gear_ratio)
        line = make_line(self.seq, self.clock_ns(), MOTOR_NAMES, positions, quat)
        self.sock.sendto(line, self.address)
        self.seq += 1
        return line


# ---------------------------------------------------------------- hardware


def open_board(interface: str, timeout_s: float = 5.0):
    import libmaster_board_sdk_pywrap as mbs  # the SDK: only here, so the packet logic needs none

    board = mbs.MasterBoardInterface(interface)
    board.Init()
    for d in range(N_MOTORS // 2):
        driver = board.GetDriver(d)
        driver.motor1.SetCurrentReference(0.0)
        driver.motor2.SetCurrentReference(0.0)
        driver.motor1.Enable()
        driver.motor2.Enable()
        driver.EnablePositionRolloverError()
        driver.SetTimeout(5)
        driver.Enable()
    start = time.monotonic()
    while not board.IsTimeout() and not board.IsAckMsgReceived():
        board.SendInit()
        time.sleep(0.001)
        if time.monotonic() - start > timeout_s:
            break
    if board.IsTimeout() or not board.IsAckMsgReceived():
        board.Stop()
        raise SystemExit(f"solo8_masterboard_bridge: no answer from the master board on {interface}")
    return board


class FakeBoard:
    """A board-shaped stand-in that moves every joint on a slow sine (for --fake and tests)."""

    class _Motor:
        def __init__(self, board, i):
            self.board, self.i = board, i

        def GetPosition(self):
            return GEAR_RATIO * 0.3 * math.sin(2 * math.pi * 0.5 * self.board.t + self.i)

        def HasIndexBeenDetected(self):
            return True

        def SetCurrentReference(self, current):
            self.board.currents[self.i] = current

    def __init__(self):
        self.t0 = time.monotonic()
        self.t = 0.0
        self.currents = [None] * N_MOTORS
        self.commands = 0
        self._motors = [self._Motor(self, i) for i in range(N_MOTORS)]

    def ParseSensorData(self):
        self.t = time.monotonic() - self.t0

    def GetMotor(self, i):
        return self._motors[i]

    def imu_data_attitude(self, axis):
        return (0.05 * math.sin(self.t), 0.1 * math.cos(self.t), 0.0)[axis]

    def SendCommand(self):
        self.commands += 1

    def IsTimeout(self):
        return False

    def Stop(self):
        pass


def parse_udp(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SystemExit(f"solo8_masterboard_bridge: '{text}' is not HOST:PORT")
    return host or "127.0.0.1", int(port)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--interface", help="network interface the master board is on (e.g. enp3s0)")
    p.add_argument("--udp", default="127.0.0.1:9870", help="where smsl-dataset record listens (HOST:PORT)")
    p.add_argument("--rate", type=float, default=500.0, help="samples per second (default 500)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--gear-ratio", type=float, default=GEAR_RATIO)
    p.add_argument("--fake", action="store_true", help="no hardware: stream a generated motion")
    args = p.parse_args(argv)
    if not args.fake and not args.interface:
        p.error("--interface is needed (or --fake)")
    board = FakeBoard() if args.fake else open_board(args.interface)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bridge = Bridge(board, sock, parse_udp(args.udp), gear_ratio=args.gear_ratio)
    period = 1.0 / args.rate
    start = next_t = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            if board.IsTimeout():
                print("solo8_masterboard_bridge: master board timed out", file=sys.stderr)
                return 1
            bridge.step()
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        board.Stop()
        sock.close()
    print(f"solo8_masterboard_bridge: sent {bridge.seq} samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
