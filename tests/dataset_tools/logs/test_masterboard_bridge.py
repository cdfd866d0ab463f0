"""The standalone master-board bridge: packet logic without hardware, against smsl's decoder."""

from __future__ import annotations

import ast
import importlib.util
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import REPO

from dataset_tools.logs.record import record
from dataset_tools.logs.rosbag import read_rosbag
from dataset_tools.logs.udp import decode_line
from dataset_tools.rotations import quat_from_rpy

SCRIPT = REPO / "tools" / "solo8_masterboard_bridge.py"


def _bridge():
    spec = importlib.util.spec_from_file_location("solo8_masterboard_bridge", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bridge_imports_nothing_from_smsl():
    tree = ast.parse(SCRIPT.read_text())
    roots = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    roots |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not roots & {"dataset_tools", "robots", "smsl_train", "numpy"}, roots
    assert roots <= {"__future__", "argparse", "json", "math", "signal", "socket", "sys", "time",
                     "libmaster_board_sdk_pywrap"}


class _Board:
    """Scripted sensor readings in the SDK's shape (motor positions on the motor side, IMU euler)."""

    class _Motor:
        def __init__(self, b, i):
            self.b, self.i = b, i

        def GetPosition(self):
            return self.b.motor_pos[self.b.k][self.i]

        def HasIndexBeenDetected(self):
            return self.i % 2 == 0

        def SetCurrentReference(self, c):
            self.b.currents.append((self.b.k, self.i, c))

    def __init__(self, motor_pos, rpy):
        self.motor_pos, self.rpy, self.k = motor_pos, rpy, -1
        self.currents, self.commands = [], 0
        self.motors = [self._Motor(self, i) for i in range(8)]

    def ParseSensorData(self):
        self.k += 1

    def GetMotor(self, i):
        return self.motors[i]

    def imu_data_attitude(self, axis):
        return self.rpy[self.k][axis]

    def SendCommand(self):
        self.commands += 1


def test_packets_carry_joint_side_angles_and_the_imu_quaternion_and_keep_the_motors_off():
    mb = _bridge()
    rng = np.random.default_rng(1)
    motor_pos = rng.uniform(-20, 20, (5, 8))
    rpy = rng.uniform(-0.5, 0.5, (5, 3))
    board = _Board(motor_pos.tolist(), rpy.tolist())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(5)
        clock = iter(range(10**9, 10**9 + 5 * 2_000_000, 2_000_000))
        bridge = mb.Bridge(board, tx, rx.getsockname(), clock_ns=lambda: next(clock))
        lines = [bridge.step() for _ in range(5)]
        received = [rx.recv(65507) for _ in range(5)]
    assert received == lines
    for k, line in enumerate(received):
        s = decode_line(line)
        assert (s.seq, s.t_ns, s.name) == (k, 10**9 + k * 2_000_000, [f"m{i}" for i in range(8)])
        assert s.position == (motor_pos[k] / 9.0).tolist()
        assert np.allclose(s.quat_xyzw, quat_from_rpy(rpy[k]), atol=1e-15)
    assert board.commands == 5 and {c for *_, c in board.currents} == {0.0} and len(board.currents) == 40


def test_fake_board_streams_into_record(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "raw.mcap"
    ready, done = threading.Event(), threading.Event()
    stats = {}

    def run():
        stats["s"] = record(
            out, "127.0.0.1", port, duration_s=60, should_stop=done.is_set, on_ready=lambda a: ready.set()
        )

    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(10)
    try:
        proc = subprocess.run(
            [sys.executable, str(SCRIPT), "--fake", "--udp", f"127.0.0.1:{port}", "--duration", "0.5", "--rate", "200"],
            capture_output=True,
            text=True,
            timeout=30,
        )
    finally:
        done.set()
        th.join(timeout=10)
    assert proc.returncode == 0, proc.stderr
    sent = int(proc.stderr.split("sent ")[1].split()[0])
    log = read_rosbag(out)
    assert sent > 50 and log.num_samples == sent == stats["s"].frames
    assert log.names == tuple(f"m{i}" for i in range(8)) and np.abs(log.position).max() <= 0.3 + 1e-12
    assert log.base_quat_xyzw is not None


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_bridge_stops_the_board_on_ctrl_c_and_sigterm_even_with_sigint_ignored(sig):
    """A process started in the background of a shell inherits SIGINT ignored: the bridge installs
    its own handlers, so both signals still end the loop through its clean stop."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, str(SCRIPT), "--fake", "--udp", f"127.0.0.1:{port}", "--duration", "60", "--rate", "200"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        time.sleep(2.0)  # past the imports, into the loop
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "sent" in err and int(err.split("sent ")[1].split()[0]) > 0


# ---------------------------------------------------------------- control mode


def _control_line(**fields) -> bytes:
    import json

    return (json.dumps({"v": 1, **fields}) + "\n").encode()


def test_control_mode_counts_the_lines_that_arrived_before_the_stop():
    """At 5 cycles per second the bridge sleeps 0.2 s between reads: lines sent just before a
    Ctrl-C are waiting in its socket when the signal ends the sleep, and the report counts them."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        client.bind(("127.0.0.1", 0))
        client.settimeout(0.5)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        proc = subprocess.Popen([sys.executable, str(SCRIPT), "--fake", "--control", f"127.0.0.1:{port}",
                                 "--duration", "60", "--rate", "5"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            hellos = 0
            for hellos in range(1, 41):  # bounded: the bridge needs a moment to bind its port
                client.sendto(_control_line(cmd="hello", seq=hellos), ("127.0.0.1", port))
                try:
                    client.recvfrom(65507)  # its first sample: it read the hello and sleeps now
                    break
                except (TimeoutError, ConnectionRefusedError):
                    continue
            for seq in range(5):
                client.sendto(_control_line(cmd="damp", seq=100 + seq, kd=0.1), ("127.0.0.1", port))
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=20)
        finally:
            proc.kill()
    assert proc.returncode == 0, err
    received = ast.literal_eval(err.split("received ")[1].strip())
    assert received["damp"] == 5 and 1 <= received["hello"] <= hellos


class _ControlBoard(_Board):
    """_Board with velocities and a gyro, and currents kept per cycle."""

    class _Motor(_Board._Motor):
        def GetVelocity(self):
            return self.b.motor_vel[self.i]

        def HasIndexBeenDetected(self):
            return self.b.index_found

    def __init__(self, motor_pos, motor_vel):
        super().__init__([motor_pos] * 1000, [(0.0, 0.0, 0.0)] * 1000)
        self.motor_vel = motor_vel
        self.index_found = True
        self.motors = [self._Motor(self, i) for i in range(8)]

    def imu_data_gyroscope(self, axis):
        return (0.1, -0.2, 0.3)[axis]

    def last_currents(self):
        return [c for k, _, c in self.currents if k == self.k]


def test_control_mode_pd_torques_limits_watchdog_and_the_smsl_decoder():
    from smsl_train.deploy.protocol import ControlLine, decode_sensor, encode_control

    mb = _bridge()
    motor_pos = [9.0 * 0.1 * i for i in range(8)]  # joint-side 0.0, 0.1, ... rad
    motor_vel = [9.0 * 1.0] * 8  # joint-side 1 rad/s
    board = _ControlBoard(motor_pos, motor_vel)
    now = [0.0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot, socket.socket(socket.AF_INET,
                                                                                socket.SOCK_DGRAM) as runtime:
        robot.bind(("127.0.0.1", 0))
        runtime.bind(("127.0.0.1", 0))
        runtime.settimeout(5)
        bridge = mb.ControlBridge(board, robot, mb.Controller(watchdog_s=0.05), monotonic=lambda: now[0])
        assert bridge.step() is None and set(board.last_currents()) == {0.0}  # off, silent until a hello

        names = [f"m{i}" for i in range(8)][::-1]  # any order, by name
        target = [0.5, 0.5, 3.5, 0.5, 0.5, 0.5, 0.5, 0.5][::-1]  # m2 beyond the position limit
        runtime.sendto(encode_control(ControlLine("pd", 3, names, target, [5.0] * 8, [0.1] * 8, 2.0)), robot.getsockname())
        time.sleep(0.05)
        line = bridge.step()
        assert runtime.recv(65507) == line
        p = decode_sensor(line)  # smsl's decoder reads the bridge's control-mode sample
        assert p.mode == "pd" and p.ack == 3 and p.gyro == [0.1, -0.2, 0.3] and p.sample.velocity == [1.0] * 8
        k = 9.0 * 0.025
        expected = []
        for i in range(8):
            t = min(0.5 if i != 2 else 3.5, 2.8)
            tau = min(max(5.0 * (t - 0.1 * i) - 0.1 * 1.0, -2.0), 2.0)  # the line's tau_max (2.0 < 2.5)
            expected.append(tau / k)
        assert np.allclose(board.last_currents(), expected)
        assert abs(board.last_currents()[2]) <= 2.0 / k + 1e-12  # the clamped m2 target saturates

        now[0] = 0.04
        bridge.step()
        assert bridge.ctl.mode == "pd"
        now[0] = 0.06  # no line for more than 50 ms: the bridge's own watchdog damps
        bridge.step()
        assert bridge.ctl.mode == "damp" and bridge.ctl.reason == "watchdog"
        assert np.allclose(board.last_currents(), [-0.2 * 1.0 / k] * 8)
        runtime.sendto(encode_control(ControlLine("pd", 4, names, target, [5.0] * 8, [0.1] * 8, 2.0)),
                       robot.getsockname())
        time.sleep(0.05)
        bridge.step()
        assert bridge.ctl.mode == "damp"  # latched: a watchdog trip is not undone by the next target

        # a partial or malformed target is ignored
        for bad in (_control_line(cmd="pd", seq=5, name=["m0"], position=[0.0], kp=[1.0], kd=[0.0], tau_max=1.0),
                    _control_line(cmd="pd", seq=6, name=names, position=[float("nan")] * 8, kp=[1.0] * 8,
                                  kd=[0.0] * 8, tau_max=1.0), b"junk\n"):
            assert mb.parse_control(bad.strip()) is None


def test_control_mode_refuses_uncalibrated_encoders_and_positions_beyond_its_limit():
    mb = _bridge()
    ctl = mb.Controller()
    line = mb.parse_control(_control_line(cmd="pd", seq=0, name=[f"m{i}" for i in range(8)], position=[0.0] * 8,
                                          kp=[5.0] * 8, kd=[0.1] * 8, tau_max=2.5))
    ctl.apply(line, 0.0)
    assert ctl.mode == "off"  # an encoder index not yet found: no PD on power-on-relative angles
    ctl.calibrated = True
    ctl.apply(line, 0.0)
    ctl.currents([0.0] * 8, [0.0] * 8, 0.001)
    assert ctl.mode == "pd"
    ctl.currents([0.0] * 7 + [3.0], [0.0] * 8, 0.002)
    assert ctl.mode == "damp" and ctl.reason == "position limit"
