"""The deploy runtime against the simulated robot, through UDP on 127.0.0.1: the observation is
the env's, the loop reproduces an in-process rollout, safety damps when it must, bad input is
refused before any target is sent, and the log converts into clips."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import time

import numpy as np
import onnxruntime as ort
import pytest
import torch

from dataset_tools.cli import main as dataset_main
from dataset_tools.logs.udp import decode_line
from smsl_train.cli import main as train_main
from smsl_train.deploy.commands import KeyboardCommands, ScheduleCommands
from smsl_train.deploy.link import JointOrder, RobotLink
from smsl_train.deploy.observation import BaseHeightEstimator, ObservationBuilder
from smsl_train.deploy.protocol import ControlLine, decode_control, decode_sensor, encode_control, encode_sensor
from smsl_train.deploy.safety import Safety, SafetyConfig
from smsl_train.deploy.sim_robot import SimRobot, SimRobotConfig, start_in_thread
from smsl_train.env import BIPED, QUADRUPED, SkillEnv
from smsl_train.env.config import EnvConfig

from .conftest import run_against_sim

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _env(n, **changes):
    return SkillEnv(EnvConfig(num_envs=n, nthread=1, policy_base_ang_vel=True, **changes))


@pytest.mark.parametrize("clock_hz", [0.0, 1.67])
def test_runtime_observation_equals_the_envs_through_the_sensor_line(clock_hz):
    env = _env(6, seed=3, gait_clock_hz=clock_hz)
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):  # random states away from the reset pose
        env.step(0.5 * torch.randn(6, 8, generator=gen))
    env.set_commands(torch.tensor([BIPED, QUADRUPED] * 3), torch.tensor([0.3, -0.2, 0.0, 0.5, -0.5, 0.1]))
    expected = env.get_observations()["policy"].numpy()
    sim = SimRobot(SimRobotConfig(port=0))
    link = RobotLink(sim.address, JointOrder(env.robot.joint_names))
    builder = ObservationBuilder(env.robot.default_pose, env.cfg.obs_scales, True, 2, gait_clock_hz=clock_hz)
    try:
        for row in range(6):
            sim.data.qpos[:] = env.backend.qpos[row].numpy()
            sim.data.qvel[:] = env.backend.qvel[row].numpy()
            sim.peer = None
            line = encode_sensor(sim.packet())  # through the wire format
            reading = link._reading(decode_sensor(line), 0)
            skill, velocity = int(env.commands.skill[row]), float(env.commands.velocity[row])
            clock_s = float(env.episode_length_buf[row]) * env.dt  # the policy's time since its start
            got = builder(reading.sensors, env.last_action[row].numpy(), skill, velocity, clock_s)
            np.testing.assert_allclose(got[0], expected[row], atol=1e-6, rtol=0)
    finally:
        link.close()
        sim.sock.close()


def test_base_height_estimate_by_kinematics_matches_the_simulator_on_four_feet():
    env = _env(1)
    est = BaseHeightEstimator(env.robot)
    sim = SimRobot(SimRobotConfig(port=0))
    sim.sock.close()
    sim._set_gains(np.full(8, 5.0), np.full(8, 0.1), 2.5)
    for _ in range(200):  # settle on four feet under PD
        sim.physics_step()
    p = sim.packet()
    h = est(np.asarray(p.sample.quat_xyzw), np.asarray(p.sample.position))
    assert abs(h - p.base_height) < 2e-3  # feet sink ~1 mm into the soft contact


def test_closed_loop_at_zero_latency_reproduces_the_in_process_rollout(exported):
    schedule = "quadruped:0.3:1,biped:0.0:1"
    summary, records, sim = run_against_sim(exported, schedule)
    policy = [r for r in records if r["mode"] == "policy"]
    assert len(policy) == 100 and summary.missed_cycles == 0 and summary.rate_limited_cycles == 0

    env = _env(1)
    start = sim.model.key("stand").id
    qpos = torch.tensor(sim.model.key_qpos[start], dtype=torch.float64)[None]
    env.backend.set_state(torch.tensor([0]), qpos, torch.zeros(1, 14, dtype=torch.float64))
    env.backend.forward(torch.tensor([0]))
    session = ort.InferenceSession(str(exported), providers=["CPUExecutionProvider"])
    worst = 0.0
    assert records[100]["mode"] == "damp"  # its observation is of the state the 100 policy cycles reached
    for rec in records[:101]:
        env.set_commands(rec["command"]["skill"], rec["command"]["velocity"])
        obs = env.get_observations()["policy"]
        worst = max(worst, float(np.abs(obs[0].numpy() - np.asarray(rec["observation"])).max()))
        action = torch.as_tensor(session.run(None, {"obs": obs.numpy()})[0]).clamp(-10, 10)
        np.testing.assert_allclose(action[0].numpy(), rec["action_raw"], atol=1e-5)
        env.last_action = action
        env.backend.set_targets(env.default_pose + env.action_scale * action)
        env.backend.step()
    # the same physics (mj_step on one MjData against mujoco.batch), the same float32 observation code
    assert worst < 1e-6, worst
    assert np.allclose(np.diff(sim.truth.t), 0.02, atol=1e-9)  # one control period per cycle


def test_trot_biped_trot_for_20_s_at_10_ms_latency_runs_at_its_rate(exported):
    """The short run's policy does not trot or stand: this checks the loop (every cycle answered,
    simulated time = cycles x 20 ms, no safety trip), not the skills (deploy-sweep with a
    trained policy measures those)."""
    from smsl_train.deploy.sweep import run_one

    r = run_one(exported, 10.0, "none")
    assert r.survived and r.alive_s == pytest.approx(20.0) and r.damping_reason is None
    assert r.missed_cycles == 0 and "MISSED" not in r.row()
    assert r.cycles == round((20.0 + 2.0) / 0.02) + 25  # start-up + schedule + stop damping


def test_a_sweep_row_names_its_missed_cycles():
    from smsl_train.deploy.sweep import SweepResult

    r = SweepResult(10.0, "none", True, 20.0, {"quadruped": 0.05}, None, 1125)
    assert "MISSED" not in r.row()
    assert dataclasses.replace(r, missed_cycles=3).row().endswith("MISSED 3 cycles")


def test_watchdog_damps_within_3_cycles_when_the_robot_stops_sending(exported):
    def mute(sim):
        sim.muted = True

    summary, records, sim = run_against_sim(exported, "quadruped:0.0:2", at_period={40: mute}, sim_wait_s=0.02)
    # the line of cycle 40 is the last one answered; cycles 41, 42, 43 get nothing
    assert [r["fresh"] for r in records[41:44]] == [False] * 3
    assert summary.first_damp_cycle == 43 and records[43]["reason"].startswith("watchdog")
    assert all(r["mode"] == "damp" for r in records[43:]) and all(r["mode"] == "policy" for r in records[:43])
    assert sim.mode == "damp" and sim.received["damp"] > 0  # the robot got the damping lines


def test_tilt_beyond_the_training_limits_damps_in_the_next_cycle(exported):
    summary, records, sim = run_against_sim(exported, "quadruped:0.0:1", at_period={20: lambda s: s.tilt_base(1.3)})
    assert summary.first_damp_cycle == 21 and records[21]["reason"].startswith("tilt")
    assert abs(records[21]["roll"]) > 1.0 and sim.mode == "damp"


def test_the_gait_clock_starts_when_the_policy_takes_over(tmp_path, exported_with_clock):
    from dataset_tools.files import InputError
    from smsl_train.deploy.runtime import load_policy

    meta = json.loads((exported_with_clock.parent / "policy.json").read_text())
    assert meta["gait_clock_hz"] == 1.67 and meta["observation_layout"][-1]["name"] == "gait_clock"
    dim = meta["observation_layout"][-1]["start"]
    summary, records, _ = run_against_sim(exported_with_clock, "quadruped:0.0:0.4", startup_s=0.1)
    clock = np.array([r["observation"][dim:] for r in records])
    modes = [r["mode"] for r in records]
    first = modes.index("policy")
    assert first == 5 and (clock[:first] == [0.0, 1.0]).all()  # the start-up ramp: the clock waits at 0
    t = np.arange(len(records) - first) * 0.02
    np.testing.assert_allclose(clock[first:], np.c_[np.sin(2 * np.pi * 1.67 * t), np.cos(2 * np.pi * 1.67 * t)],
                               atol=1e-6)
    shutil.copy(exported_with_clock, tmp_path / "policy.onnx")  # without the clock's frequency
    meta.pop("gait_clock_hz")
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="differs from the metadata inside the ONNX"):
        load_policy(tmp_path / "policy.onnx")
    import onnx  # an ONNX file without embedded metadata: policy.json alone must be consistent

    model = onnx.load(str(exported_with_clock))
    del model.metadata_props[:]
    onnx.save(model, str(tmp_path / "policy.onnx"))
    with pytest.raises(InputError, match="gait clock column but no gait_clock_hz"):
        load_policy(tmp_path / "policy.onnx")


def _with_metadata(policy_path, folder, **changes):
    """A copy of an exported policy in ``folder`` with its metadata changed, in policy.json and
    inside the ONNX file alike (as an export with those settings writes them)."""
    import onnx

    meta = {**json.loads((policy_path.parent / "policy.json").read_text()), **changes}
    model = onnx.load(str(policy_path))
    for prop in model.metadata_props:
        if prop.key == "smsl.metadata":
            prop.value = json.dumps(meta)
    onnx.save(model, str(folder / "policy.onnx"))
    (folder / "policy.json").write_text(json.dumps(meta))
    return folder / "policy.onnx"


def test_the_gait_clock_restarts_where_the_skill_command_changes(tmp_path, exported_with_clock, exported):
    from dataset_tools.files import InputError
    from smsl_train.deploy.runtime import load_policy

    policy = _with_metadata(exported_with_clock, tmp_path, gait_clock_restarts_at_switch=True)
    dim = json.loads((tmp_path / "policy.json").read_text())["observation_layout"][-1]["start"]
    # a new velocity keeps the clock; a new skill restarts it
    _, records, _ = run_against_sim(policy, "quadruped:0.0:0.2,quadruped:0.3:0.2,biped:0.0:0.1", startup_s=0.1)
    clock = np.array([r["observation"][dim:] for r in records])
    first = [r["mode"] for r in records].index("policy")
    change = [r["command"]["skill"] for r in records].index(BIPED)
    assert first == 5 and change == 20 and len(records) > change + 2
    t = np.r_[np.arange(change - first), np.arange(len(records) - change)] * 0.02
    np.testing.assert_allclose(clock[first:], np.c_[np.sin(2 * np.pi * 1.67 * t), np.cos(2 * np.pi * 1.67 * t)],
                               atol=1e-6)
    clockless = tmp_path / "clockless"
    clockless.mkdir()
    with pytest.raises(InputError, match="restarts at a switch, but its observation has no gait clock"):
        load_policy(_with_metadata(exported, clockless, gait_clock_restarts_at_switch=True))


def _serve(cfg=None):
    return start_in_thread(cfg or SimRobotConfig(port=0, lockstep=True))


def _bad(tmp_path, exported, how):
    d = tmp_path / how
    d.mkdir()
    meta = json.loads((exported.parent / "policy.json").read_text())
    if how == "obs-size":
        torch.onnx.export(torch.nn.Linear(30, 8), (torch.zeros(1, 30),), str(d / "policy.onnx"), input_names=["obs"],
                          output_names=["actions"], dynamo=False)
        (d / "policy.json").write_text(json.dumps(meta))
    elif how == "joint-order":
        shutil.copy(exported, d / "policy.onnx")
        meta["joint_names"] = meta["joint_names"][2:] + meta["joint_names"][:2]
        (d / "policy.json").write_text(json.dumps(meta))
    elif how == "no-metadata":
        shutil.copy(exported, d / "policy.onnx")
    return d / "policy.onnx"


@pytest.mark.parametrize("how,words", [("obs-size", "size 30"), ("joint-order", "joint order"),
                                       ("no-metadata", "policy.json is missing"), ("unreachable", "no sensor line")])
def test_bad_input_is_one_line_exit_2_and_no_target_is_sent(tmp_path, exported, capsys, how, words):
    import socket

    sim = thread = silent = None
    if how == "unreachable":  # a port where nothing answers (a socket of its own): it only counts what arrives
        silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        policy = exported
    else:
        sim, thread = _serve()
        port = sim.address[1]
        policy = _bad(tmp_path, exported, how)
    schedule = tmp_path / "s.txt"
    schedule.write_text("quadruped:0.0:1\n")
    try:
        rc = train_main(["deploy", str(policy), "--robot", f"udp://127.0.0.1:{port}", "--schedule", str(schedule),
                         "--sim-clock", "--connect-timeout", "0.3"])
    finally:
        if sim is not None:
            sim.close()
            thread.join(5)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and words in err[0], err
    if silent is not None:
        silent.setblocking(False)
        got = []
        while True:
            try:
                got.append(decode_control(silent.recv(65507)).cmd)
            except BlockingIOError:
                break
        silent.close()
        assert got and set(got) == {"hello"}  # it asked, and sent nothing else
    else:
        assert sim.received["pd"] == sim.received["damp"] == 0 and sim.mode == "off"


def test_sensor_lines_with_other_joint_names_are_refused_before_any_target(tmp_path, exported):
    from dataset_tools.files import InputError
    from smsl_train.deploy.runtime import DeployConfig, Runtime, load_policy

    sim, thread = _serve()
    sim.names = [f"m{i}" for i in range(8)]  # a bridge's motor names without --mapping
    policy, robot = load_policy(exported)
    link = RobotLink(sim.address, JointOrder(robot.joint_names))
    try:
        with pytest.raises(InputError, match="lack joints"):
            Runtime(policy, robot, link, ScheduleCommands.from_file(_schedule(tmp_path)), DeployConfig(sim_clock=True)).run()
    finally:
        link.close()
        sim.close()
        thread.join(5)
    assert sim.received["pd"] == sim.received["damp"] == 0


def _schedule(tmp_path, text="quadruped:0.2:0.6\n# then stand\nbiped:0.0:0.4\n"):
    p = tmp_path / "schedule.txt"
    p.write_text(text)
    return p


def test_cli_log_has_every_cycle_and_converts_into_a_clip(tmp_path, exported, capsys):
    sim, thread = _serve()
    log = tmp_path / "run.mcap"
    try:
        rc = train_main(["deploy", str(exported), "--robot", f"udp://127.0.0.1:{sim.address[1]}", "--schedule",
                         str(_schedule(tmp_path)), "--sim-clock", "--startup-s", "0.4", "--log", str(log)])
    finally:
        sim.close()
        thread.join(5)
    assert rc == 0, capsys.readouterr()
    from mcap.reader import make_reader

    with open(log, "rb") as fh:
        cycles = [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages(topics=["/deploy/cycle"])]
    n = round((0.6 + 0.4) / 0.02) + 25  # schedule + stop damping
    assert [c["cycle"] for c in cycles] == list(range(n))
    assert [c["mode"] for c in cycles[:20]] == ["startup"] * 20 and cycles[20]["mode"] == "policy"
    assert cycles[-1]["mode"] == "damp" and cycles[-1]["reason"] == "command source ended"
    assert set(cycles[30]) >= {"observation", "action", "command", "timing_ms", "sensor_seq", "target"}
    assert len(cycles[30]["observation"]) == 35 and cycles[40]["command"] == {"skill": BIPED, "velocity": 0.0}
    capsys.readouterr()
    assert dataset_main(["convert", str(log), "-o", str(tmp_path / "clip.mcap"), "--skill", "quadruped",
                         "--no-trim"]) == 0
    from dataset_tools import load_clip

    clip = load_clip(tmp_path / "clip.mcap")
    assert clip.num_frames >= n - 2 and clip.joint_names[0] == "FL_HFE"


def test_sigterm_damps_then_stops(tmp_path, exported):
    sim, thread = _serve()
    proc = subprocess.Popen([sys.executable, "-m", "smsl_train.cli", "deploy", str(exported), "--robot",
                             f"udp://127.0.0.1:{sim.address[1]}", "--schedule", str(_schedule(tmp_path, "quadruped:0:600")),
                             "--sim-clock", "--startup-s", "0.2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        # bounded: up to 300 s for the process to start and send 30 lines (its imports alone took
        # over 60 s on 2 cores shared with two trainings, and a SIGTERM before the handler is
        # installed kills it)
        for _ in range(3000):
            if sim.received["pd"] >= 30 or proc.poll() is not None:
                break
            time.sleep(0.1)
        started = sim.received["pd"] >= 30
        proc.terminate()
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        sim.close()
        thread.join(5)
    assert started, f"the deploy process sent {sim.received['pd']} targets before the SIGTERM: {err}"
    assert proc.returncode == 0, err
    assert sim.received["damp"] == 25 and sim.mode == "damp" and "SIGTERM" not in err
    assert "damp 25" in out


def test_dry_run_sends_no_targets(exported):
    summary, records, sim = run_against_sim(exported, "quadruped:0.1:0.4", dry_run=True, startup_s=1.0)
    assert sim.received["pd"] == sim.received["damp"] == 0 and sim.received["hello"] >= 20
    assert {r["mode"] for r in records} == {"dry-run", "damp"} and all(r["target"] for r in records[:20])


def test_safety_rate_limit_joint_clamp_and_startup_ramp(solo8):
    s = Safety(SafetyConfig(max_target_rate=5.0, startup_s=1.0), solo8.default_pose, solo8.joint_limits.lower,
               solo8.joint_limits.upper, 0.5, 10.0, 0.02)
    last = np.zeros(8)
    a, limited = s.action(np.array([1.0, -1.0, 0.1, np.nan, 50, 0, 0, 0]), last)
    assert limited and np.allclose(a, [0.2, -0.2, 0.1, 0, 0.2, 0, 0, 0])  # 5 rad/s x 0.02 s / 0.5
    t = s.target(np.array([100.0, -100.0, 0, 0, 0, 0, 0, 0]))
    assert t[0] == solo8.joint_limits.upper[0] and t[1] == solo8.joint_limits.lower[1]
    start = np.zeros(8)
    assert np.allclose(s.startup_target(start, 0.0), start) and np.allclose(s.startup_target(start, 1.0),
                                                                            solo8.default_pose)
    mid = s.startup_target(start, 0.5)
    assert np.allclose(mid, 0.5 * solo8.default_pose)
    for _ in range(2):
        s.sensor_cycle(False)
    assert not s.damping
    s.sensor_cycle(True)
    s.sensor_cycle(False)
    assert not s.damping  # the count restarts with each line
    s.check_tilt(1.57, 0.0)  # the bipedal stance is not a tilt
    assert not s.damping
    s.check_tilt(0.0, 1.2)
    assert s.damping and s.damping_reason.startswith("tilt")


def test_protocol_lines_round_trip_and_sensor_lines_stay_valid_recording_samples():
    sim = SimRobot(SimRobotConfig(port=0, joint_pos_noise=0.01, imu_bias_rpy=(0.02, 0.0, 0.0)))
    sim.sock.close()
    p = sim.packet()
    line = encode_sensor(p)
    back = decode_sensor(line)
    assert back == p
    s = decode_line(line)  # what smsl-dataset record reads
    assert s.position == p.sample.position and s.velocity == p.sample.velocity
    pd = ControlLine("pd", 7, ["a", "b"], [0.1, 0.2], [5.0, 5.0], [0.1, 0.1], 2.5)
    assert decode_control(encode_control(pd)) == pd
    damp = ControlLine("damp", 8, damping=0.3)
    assert decode_control(encode_control(damp)) == damp
    from dataset_tools.logs.udp import ProtocolError

    for bad in (b'{"v":2,"cmd":"hello","seq":0}', b'{"v":1,"cmd":"jump","seq":0}',
                b'{"v":1,"cmd":"damp","seq":0,"kd":-1}', b'{"v":1,"cmd":"pd","seq":0,"name":["a"],"position":[1]}'):
        with pytest.raises(ProtocolError):
            decode_control(bad)


def test_sim_robot_latency_delays_the_targets_effect():
    """A PD line acts latency_s of simulated time after it arrives (quantised to 5 ms)."""
    moved = {}
    for latency in (0.0, 0.01):
        sim = SimRobot(SimRobotConfig(port=0, lockstep=True, latency_s=latency))
        sim.sock.close()
        sim._queue([ControlLine("pd", 0, sim.names, [0.0] * 8, [5.0] * 8, [0.1] * 8, 2.5)])
        ctrl = []
        for _ in range(4):
            sim.physics_step()
            ctrl.append(sim.data.ctrl[0])
        moved[latency] = ctrl
    assert moved[0.0][0] == 0.0 and moved[0.01][:2] == [0.8, 0.8] and moved[0.01][2] == 0.0


def test_gamepad_events_to_commands():
    from types import SimpleNamespace as NS

    from smsl_train.deploy.commands import GamepadCommands

    # Linux input event codes (linux/input-event-codes.h), as evdev.ecodes names them
    codes = NS(EV_KEY=1, EV_ABS=3, ABS_Y=1, BTN_SOUTH=0x130, BTN_EAST=0x131, BTN_START=0x13B)

    class Pad:  # a stick of 0..255 (up = 0), the events queued as a real device would hand them out
        def __init__(self):
            self.queue = []

        def absinfo(self, code):
            assert code == codes.ABS_Y
            return NS(min=0, max=255)

        def read_one(self):
            return self.queue.pop(0) if self.queue else None

    pad = Pad()
    cmd = GamepadCommands(pad, codes)
    assert cmd.poll(0.0) == (QUADRUPED, 0.0)  # nothing pressed: stand still on four legs
    pad.queue = [NS(type=codes.EV_ABS, code=codes.ABS_Y, value=0)]  # stick fully forward
    assert cmd.poll(0.02) == (QUADRUPED, 0.5)
    pad.queue = [NS(type=codes.EV_ABS, code=codes.ABS_Y, value=128)]  # centre (one count off the middle)
    assert cmd.poll(0.04) == (QUADRUPED, 0.0)
    pad.queue = [NS(type=codes.EV_KEY, code=codes.BTN_EAST, value=1), NS(type=codes.EV_KEY, code=codes.BTN_EAST, value=0),
                 NS(type=codes.EV_ABS, code=codes.ABS_Y, value=204)]  # B, then the stick back a fifth
    assert cmd.poll(0.06) == (BIPED, -0.3)
    pad.queue = [NS(type=codes.EV_KEY, code=codes.BTN_SOUTH, value=1)]
    assert cmd.poll(0.08) == (QUADRUPED, -0.3)
    pad.queue = [NS(type=codes.EV_KEY, code=codes.BTN_START, value=1)]
    assert cmd.poll(0.10) is None  # START: the runtime stops


def test_schedule_file_and_keyboard_commands(tmp_path):
    from dataset_tools.files import InputError

    s = ScheduleCommands.from_file(_schedule(tmp_path))
    assert s.poll(0.0) == (QUADRUPED, 0.2) and s.poll(0.7) == (BIPED, 0.0) and s.poll(1.0) is None
    with pytest.raises(InputError, match="unknown skill"):
        ScheduleCommands.from_file(_schedule(tmp_path, "trot:0.2:1\n"))
    k = KeyboardCommands(stream=open("/dev/null"))
    for ch in "bwww":
        k.key(ch)
    assert (k.skill, k.velocity) == (BIPED, 0.3)
    for ch in "ssssssssq":
        k.key(ch)
    assert (k.skill, k.velocity) == (QUADRUPED, -0.5)
    k.key("x")
    assert k.quit


def test_sim_robot_refuses_a_latency_beyond_40_ms():
    from dataset_tools.files import InputError

    with pytest.raises(InputError, match="0-40 ms"):
        SimRobot(SimRobotConfig(port=0, latency_s=0.05))


def test_sim_robot_cli_serves_and_stops_by_itself():
    proc = subprocess.run([sys.executable, "-m", "smsl_train.cli", "sim-robot", "--port", "0", "--duration", "0.5"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "listening on udp://127.0.0.1:" in proc.stderr, proc.stderr



def test_deploy_benchmark_runs_small():
    from test_bench import run_bench

    names = run_bench("bench_deploy.py", "--cycles", "30", timeout=300)
    assert names == ["deploy_cycle_compute_median", "deploy_period_jitter_p99"]


def test_sim_robot_gaps_mass_friction_imu_bias_packet_loss_and_its_own_watchdog():
    nominal = SimRobot(SimRobotConfig(port=0))
    nominal.sock.close()
    cfg = SimRobotConfig(port=0, added_mass=0.5, friction=0.6, imu_bias_rpy=(0.02, 0.0, 0.0),
                         gyro_bias=(0.1, 0.0, -0.1), packet_loss=0.5, seed=1)
    sim = SimRobot(cfg)
    base, ground = sim.base, sim.model.geom("ground").id
    assert sim.model.body_mass[base] == pytest.approx(nominal.model.body_mass[base] + 0.5)
    assert sim.model.body_subtreemass[0] == pytest.approx(nominal.model.body_subtreemass[0] + 0.5)
    assert sim.model.geom_friction[ground, 0] == 0.6
    p = sim.packet()
    q_true = sim.data.qpos[3:7]
    q_imu = np.array([p.sample.quat_xyzw[3], *p.sample.quat_xyzw[:3]])
    assert 2 * np.arccos(min(1.0, abs(float(q_true @ q_imu)))) == pytest.approx(0.02, abs=1e-9)
    np.testing.assert_allclose(np.asarray(p.gyro) - sim.data.qvel[3:6], [0.1, 0.0, -0.1], atol=1e-12)
    with __import__("socket").socket(2, 2) as rx:  # AF_INET, SOCK_DGRAM
        rx.bind(("127.0.0.1", 0))
        rx.setblocking(False)
        sim.peer = rx.getsockname()
        for _ in range(400):
            sim.send_sensors()
        got = 0
        while True:
            try:
                rx.recv(65507)
                got += 1
            except BlockingIOError:
                break
    assert 150 < got < 250  # half of 400 lost (seeded: the same count each run)
    sim.sock.close()
    # its own watchdog: PD, then no control line for more than 0.1 s of simulated time
    sim._queue([ControlLine("pd", 0, sim.names, list(sim.robot.default_pose), [5.0] * 8, [0.1] * 8, 2.5)])
    for _ in range(20):
        sim.physics_step()
    assert sim.mode == "pd"
    for _ in range(5):
        sim.physics_step()
    assert sim.mode == "damp"


def test_deploy_sweep_cli_writes_its_table_and_json(tmp_path, exported, capsys):
    out = tmp_path / "sweep.json"
    assert train_main(["deploy-sweep", str(exported), "--latency-ms", "0,40", "--noise", "paper",
                       "--schedule", "quadruped:0.3:0.4,biped:0.0:0.2", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [(r["latency_ms"], r["noise"]) for r in rows] == [(0.0, "paper"), (40.0, "paper")]
    assert all(set(r["tracking_error"]) == {"biped", "quadruped"} for r in rows)
    assert len(capsys.readouterr().out.strip().splitlines()) == 3
    assert train_main(["deploy-sweep", str(exported), "--noise", "loud"]) == 2
    assert "unknown level" in capsys.readouterr().err
    assert train_main(["deploy-sweep", str(exported), "--seeds", "0"]) == 2
    assert "--seeds 0" in capsys.readouterr().err


def test_deploy_sweep_seeds_repeat_noisy_conditions_and_count_the_living(tmp_path, exported, capsys):
    out = tmp_path / "sweep.json"
    assert train_main(["deploy-sweep", str(exported), "--latency-ms", "0", "--noise", "none,paper", "--seeds", "3",
                       "--schedule", "quadruped:0.3:0.4", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())
    # without noise one run (deterministic), with noise one per seed, each seed's own noise
    assert [(r["noise"], r["seed"]) for r in rows] == [("none", 0), ("paper", 0), ("paper", 1), ("paper", 2)]
    assert len({r["tracking_error"]["quadruped"] for r in rows[1:]}) == 3
    printed = capsys.readouterr().out.strip().splitlines()
    summary = printed[printed.index("per condition:") + 1:]
    lived = [sum(r["survived"] for r in rows[:1]), sum(r["survived"] for r in rows[1:])]
    assert [line.split("lived ")[1].split("  ")[0] for line in summary] == [f"{lived[0]} of 1", f"{lived[1]} of 3"]


def test_startup_ramps_from_the_measured_pose_to_the_default_pose(exported, solo8):
    folded = np.array([1.3, -2.5, 1.3, -2.5, 1.0, -2.0, 1.0, -2.0])
    qpos = np.concatenate(([0.0, 0.0, 0.25, 1.0, 0.0, 0.0, 0.0], folded))
    summary, records, sim = run_against_sim(exported, "quadruped:0.0:1.6", startup_s=1.0, qpos=qpos)
    assert [r["mode"] for r in records[:51]] == ["startup"] * 50 + ["policy"]
    np.testing.assert_allclose(records[0]["target"], folded, atol=1e-12)  # starts where the robot is
    np.testing.assert_allclose(records[49]["target"], solo8.default_pose, atol=2e-3)
    steps = np.abs(np.diff([r["target"] for r in records[:50]], axis=0)).max()
    assert steps < 0.05  # rad per cycle: slow
    # at the hand-over the robot stands as one held at the default pose for 2 s does (kp = 5 sags
    # under its weight)
    held = SimRobot(SimRobotConfig(port=0))
    held.sock.close()
    held._set_gains(np.full(8, 5.0), np.full(8, 0.1), 2.5)
    held.data.ctrl[:] = solo8.default_pose
    for _ in range(400):
        held.physics_step()
    sag = held.data.qpos[7:] - solo8.default_pose
    joint_pos_rel = np.asarray(records[50]["observation"][5:13])
    assert np.abs(joint_pos_rel - sag).max() < 0.1 and not any(sim.truth.fell[:50])


def test_sweep_falls_follow_the_training_contact_grace():
    from smsl_train.deploy.sweep import falls

    # 50 Hz records; halves start at 0 s (policy start) and 1 s (a switch to skill 0); grace 0.5 s
    times = [0.02 * k for k in range(100)]
    skills = [1] * 50 + [0] * 50
    touching = [()] * 100
    touching[10] = ("upper_legs",)  # 0.2 s into the first half: forgiven
    touching[60] = ("lower_legs",)  # 0.2 s after the switch: forgiven
    touching[62] = ("base",)  # the base is never forgiven
    touching[80] = ("upper_legs",)  # 0.6 s after the switch: past the grace
    fell, graced = falls(times, skills, touching, [0.0, 1.0], (0.5, 0.5), ("base",))
    assert [k for k, f in enumerate(fell) if f] == [62, 80]
    assert [k for k, g in enumerate(graced) if g] == [10, 60]
    # a policy trained without a grace: every contact is a fall
    fell, graced = falls(times, skills, touching, [0.0, 1.0])
    assert [k for k, f in enumerate(fell) if f] == [10, 60, 62, 80] and not any(graced)
