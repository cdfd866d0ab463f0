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

Control mode (``--control HOST:PORT``, for ``smsl-train deploy``): the bridge listens there for
control lines (protocol version CONTROL_VERSION, documented in docs/deploy.md and in
smsl_train/deploy/protocol.py): "hello" (stream sensor lines to me), "pd" (joint-side position
targets, kp, kd, torque limit per motor, by motor name), "damp" (torque = -kd x velocity), "off".
Every board cycle it computes the PD torque from the newest targets and the encoders, clamps it
to its own torque limit and the line's, converts it to current (torque / (gear x k_t)), clamps
the current, and sends one sensor line (with velocity, gyro, mode and the last applied seq) to
the runtime. Its own safety, whatever the runtime sends: no "pd" before every encoder has found
its index (positions are relative to power-on until then), targets clamped to +-max_position, a
measured position beyond it -> damping, and a watchdog: no control line for watchdog_s while in
"pd" -> damping. Motors are off until the first "pd" or "damp" line.
CHECK BEFORE USE: the IMU's gyro axes are sent as the board reports them; on a Solo8 they must be
turned into the base frame (ODRI's solo12 code swaps x and y and flips z).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import socket
import sys
import time

PROTOCOL_VERSION = 1
CONTROL_VERSION = 1
N_MOTORS = 8  # Solo8: 4 motor drivers x 2 motors
GEAR_RATIO = 9.0  # Solo8 actuator module gear ratio (ODRI): joint angle = motor angle / 9
MOTOR_NAMES = tuple(f"m{i}" for i in range(N_MOTORS))
TORQUE_CONSTANT = 0.025  # N m/A, Solo8 motor (ODRI); joint torque = k_t x gear x current
MAX_CURRENT = 12.0  # A, the Solo8 drivers' current limit (ODRI)
MAX_TORQUE = 2.5  # N m joint-side, k_t x gear x 12 A = 2.7 clipped to 2.5 (robots/solo8.toml)
MAX_POSITION = 2.8  # rad joint-side, the ODRI driver safety limit of the KFE (robots/solo8.toml)
WATCHDOG_S = 0.05  # s without a control line in "pd" -> damping (2.5 cycles of a 50 Hz runtime)
DAMPING_KD = 0.2  # N m s/rad joint-side, the bridge's damping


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


def make_line(seq: int, t_ns: int, names, positions, quat_xyzw=None, *, velocity=None, gyro=None, mode=None,
              ack=None) -> bytes:
    """One sample of the protocol: a JSON object and a newline (floats in shortest round-trip form);
    the keyword fields are the control mode's (velocity rad/s, gyro rad/s, mode, last applied seq)."""
    if len(names) != len(positions):
        raise ValueError(f"{len(names)} names but {len(positions)} positions")
    values = [float(p) for p in positions]
    if not all(math.isfinite(v) for v in values):
        raise ValueError("positions must be finite")
    obj = {"v": PROTOCOL_VERSION, "seq": int(seq), "t_ns": int(t_ns), "name": list(names), "position": values}
    if quat_xyzw is not None:
        obj["quat_xyzw"] = [float(q) for q in quat_xyzw]
    if velocity is not None:
        obj["velocity"] = [float(v) for v in velocity]
    if gyro is not None:
        obj["gyro"] = [float(g) for g in gyro]
    if mode is not None:
        obj["mode"] = mode
    if ack is not None:
        obj["ack"] = int(ack)
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode()


def _numbers(obj: dict, key: str, n: int):
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        return None
    if not all(not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x) for x in v):
        return None
    return [float(x) for x in v]


def parse_control(line: bytes):
    """A control line as a dict (cmd, seq and the command's fields), or None when it is not one."""
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        return None
    if not isinstance(obj, dict) or obj.get("v") != CONTROL_VERSION:
        return None
    cmd, seq = obj.get("cmd"), obj.get("seq")
    if cmd not in ("hello", "pd", "damp", "off") or isinstance(seq, bool) or not isinstance(seq, int):
        return None
    out = {"cmd": cmd, "seq": seq}
    if cmd == "pd":
        names = obj.get("name")
        if not isinstance(names, list) or sorted(names) != sorted(MOTOR_NAMES):
            return None  # every motor, by name, or nothing: a partial target is not applied
        order = [names.index(m) for m in MOTOR_NAMES]
        fields = {k: _numbers(obj, k, N_MOTORS) for k in ("position", "kp", "kd")}
        tau = obj.get("tau_max")
        if any(v is None for v in fields.values()) or isinstance(tau, bool) or not isinstance(tau, int | float):
            return None
        if not math.isfinite(tau) or tau < 0 or min(fields["kp"]) < 0 or min(fields["kd"]) < 0:
            return None
        out.update({k: [v[i] for i in order] for k, v in fields.items()}, tau_max=float(tau))
    elif cmd == "damp":
        kd = obj.get("kd")
        if isinstance(kd, bool) or not isinstance(kd, int | float) or not math.isfinite(kd) or kd < 0:
            return None
        out["kd"] = float(kd)
    return out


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


class Controller:
    """The control mode's state: mode, targets, gains; torques -> currents with the bridge's limits."""

    def __init__(self, *, max_position=MAX_POSITION, max_torque=MAX_TORQUE, max_current=MAX_CURRENT,
                 watchdog_s=WATCHDOG_S, damping_kd=DAMPING_KD, gear_ratio=GEAR_RATIO, torque_constant=TORQUE_CONSTANT):
        self.max_position, self.max_torque, self.max_current = max_position, max_torque, max_current
        self.watchdog_s, self.damping_kd = watchdog_s, damping_kd
        self.gear_ratio, self.torque_constant = gear_ratio, torque_constant
        self.mode = "off"
        self.reason = None  # why the bridge itself chose damping
        self.target = self.kp = self.kd = [0.0] * N_MOTORS
        self.tau_max = 0.0
        self.kd_damp = damping_kd
        self.last_line_s = None
        self.ack = None
        # PD needs absolute joint angles: until every encoder has found its index, positions are
        # relative to power-on and "pd" lines are not applied.
        self.calibrated = False

    def apply(self, line: dict, now_s: float) -> None:
        cmd = line["cmd"]
        if cmd != "hello":
            self.last_line_s = now_s
            self.ack = line["seq"]
        if cmd == "pd" and self.reason is None and self.calibrated:
            self.target = [min(max(p, -self.max_position), self.max_position) for p in line["position"]]
            self.kp, self.kd, self.tau_max = line["kp"], line["kd"], min(line["tau_max"], self.max_torque)
            self.mode = "pd"
        elif cmd == "damp":
            self.mode, self.kd_damp = "damp", line["kd"]
        elif cmd == "off":
            self.mode = "off"

    def currents(self, positions, velocities, now_s: float) -> list[float]:
        """Motor currents (A) for joint-side positions (rad) and velocities (rad/s)."""
        if self.mode == "pd" and self.last_line_s is not None and now_s - self.last_line_s > self.watchdog_s:
            self.mode, self.kd_damp, self.reason = "damp", self.damping_kd, "watchdog"
        if self.mode == "pd" and any(abs(p) > self.max_position for p in positions):
            self.mode, self.kd_damp, self.reason = "damp", self.damping_kd, "position limit"
        if self.mode == "off":
            return [0.0] * N_MOTORS
        if self.mode == "damp":
            torques = [-self.kd_damp * v for v in velocities]
            limit = self.max_torque
        else:
            torques = [kp * (t - p) - kd * v
                       for kp, kd, t, p, v in zip(self.kp, self.kd, self.target, positions, velocities, strict=True)]
            limit = self.tau_max
        k = self.gear_ratio * self.torque_constant
        return [min(max(min(max(tau, -limit), limit) / k, -self.max_current), self.max_current) for tau in torques]


class ControlBridge:
    """One control-mode cycle: read control lines, parse sensors, set currents, send the sample."""

    def __init__(self, board, sock, controller: Controller, *, gear_ratio=GEAR_RATIO, clock_ns=time.time_ns,
                 monotonic=time.monotonic):
        self.board, self.sock, self.ctl = board, sock, controller
        self.gear_ratio, self.clock_ns, self.monotonic = gear_ratio, clock_ns, monotonic
        self.peer = None
        self.seq = 0
        self.received = {"hello": 0, "pd": 0, "damp": 0, "off": 0}
        self.sock.setblocking(False)

    def receive(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65507)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            for raw in data.split(b"\n"):
                line = parse_control(raw) if raw.strip() else None
                if line is None:
                    continue
                self.received[line["cmd"]] += 1
                self.peer = None if line["cmd"] == "off" else addr
                self.ctl.apply(line, self.monotonic())

    def step(self):
        self.receive()
        b = self.board
        b.ParseSensorData()
        positions, quat, found = read_sample(b, self.gear_ratio)
        self.ctl.calibrated = all(found)
        velocities = [b.GetMotor(i).GetVelocity() / self.gear_ratio for i in range(N_MOTORS)]
        for i, current in enumerate(self.ctl.currents(positions, velocities, self.monotonic())):
            b.GetMotor(i).SetCurrentReference(current)
        b.SendCommand()
        if self.peer is None:
            return None
        gyro = [b.imu_data_gyroscope(i) for i in range(3)]
        line = make_line(self.seq, self.clock_ns(), MOTOR_NAMES, positions, quat, velocity=velocities, gyro=gyro,
                         mode=self.ctl.mode, ack=self.ctl.ack)
        self.seq += 1
        try:
            self.sock.sendto(line, self.peer)
        except OSError:
            pass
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

        def GetVelocity(self):
            return GEAR_RATIO * 0.3 * 2 * math.pi * 0.5 * math.cos(2 * math.pi * 0.5 * self.board.t + self.i)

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

    def imu_data_gyroscope(self, axis):
        return (0.05 * math.cos(self.t), -0.1 * math.sin(self.t), 0.0)[axis]

    def SendCommand(self):
        self.commands += 1

    def IsTimeout(self):
        return False

    def Stop(self):
        pass


def parse_udp(text: str, *, listen: bool = False) -> tuple[str, int]:
    """HOST:PORT; port 0 only where the bridge listens (the system picks a free port)."""
    host, _, port = text.rpartition(":")
    lowest = 0 if listen else 1
    if not port.isdigit() or not lowest <= int(port) < 65536:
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
    p.add_argument("--control", metavar="HOST:PORT",
                   help="control mode: listen here for smsl-train deploy's control lines (PD targets); "
                        "port 0 picks a free one, printed on the first line")
    p.add_argument("--max-position", type=float, default=MAX_POSITION, help="rad, joint-side target limit")
    p.add_argument("--max-torque", type=float, default=MAX_TORQUE, help="N m, joint-side torque limit")
    p.add_argument("--max-current", type=float, default=MAX_CURRENT, help="A, motor current limit")
    p.add_argument("--watchdog-ms", type=float, default=WATCHDOG_S * 1e3, help="ms without a line -> damping")
    args = p.parse_args(argv)
    if not args.fake and not args.interface:
        p.error("--interface is needed (or --fake)")
    if args.control:
        control_address = parse_udp(args.control, listen=True)
    board = FakeBoard() if args.fake else open_board(args.interface)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if args.control:
        try:
            sock.bind(control_address)
        except OSError as exc:
            board.Stop()
            raise SystemExit(f"solo8_masterboard_bridge: cannot listen on {args.control} ({exc.strerror})") from None
        # The bound address, so that a caller can give port 0 and learn which port it got.
        host, port = sock.getsockname()[:2]
        print(f"solo8_masterboard_bridge: listening on udp://{host}:{port}", flush=True)
        controller = Controller(max_position=args.max_position, max_torque=args.max_torque,
                                max_current=args.max_current, watchdog_s=args.watchdog_ms / 1e3,
                                gear_ratio=args.gear_ratio)
        bridge = ControlBridge(board, sock, controller, gear_ratio=args.gear_ratio)
    else:
        bridge = Bridge(board, sock, parse_udp(args.udp), gear_ratio=args.gear_ratio)
    period = 1.0 / args.rate
    _stop_on_signals()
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
        board.Stop()  # first: nothing after it may keep the motors running
        if args.control:
            # Lines already delivered when the stop came are read, so the report counts every line
            # the runtime sent before it; they reach no motor, the board is stopped.
            bridge.receive()
        sock.close()
    received = f", received {bridge.received}" if args.control else ""
    print(f"solo8_masterboard_bridge: sent {bridge.seq} samples{received}", file=sys.stderr)
    return 0


def _stop_on_signals() -> None:
    """Ctrl-C and SIGTERM (a service manager's stop) end the loop through KeyboardInterrupt, so the
    board is stopped on every exit. Installed explicitly: a process started in the background of a
    non-interactive shell inherits SIGINT ignored, and Python then installs no handler of its own."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)


if __name__ == "__main__":
    sys.exit(main())
