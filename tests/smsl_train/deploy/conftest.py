"""A policy exported from a short training (one PPO iteration on 16 envs), and helpers to run the
runtime against a lockstep sim robot in this process, over UDP on 127.0.0.1."""

from __future__ import annotations

import dataclasses

import pytest

from smsl_train.deploy.commands import ScheduleCommands
from smsl_train.deploy.runtime import DeployConfig, load_policy
from smsl_train.deploy.safety import SafetyConfig
from smsl_train.deploy.sim_robot import SimRobotConfig, start_in_thread
from smsl_train.deploy.sweep import run_on_sim
from smsl_train.trainer.play import parse_schedule


def _train_and_export(root, gait_clock_hz: float):
    """policy.onnx (+ policy.json) of the cpu preset after one training iteration on 16 envs, with
    a gait clock of this frequency (0: none, and so no contact schedule on it)."""
    from smsl_train.env.config import CommandConfig
    from smsl_train.trainer.config import preset
    from smsl_train.trainer.export import export_run
    from smsl_train.trainer.runner import build_runner, load_motions, train
    from smsl_train.trainer.synthetic_clips import write_synthetic_clips

    write_synthetic_clips(root / "clips")
    paths = sorted((root / "clips").glob("*.mcap"))
    cfg = preset("smsl", "cpu")
    env = dataclasses.replace(cfg.env, num_envs=16, commands=CommandConfig(episode_steps=40, switch_step=20),
                              gait_clock_hz=gait_clock_hz)
    amp = dataclasses.replace(cfg.amp, mini_batch_size=256, replay_size=4096,
                              gait_schedule_raised=cfg.amp.gait_schedule_raised if gait_clock_hz > 0 else None)
    cfg = dataclasses.replace(cfg, env=env, amp=amp, ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=8), save_interval=1)
    train(build_runner(cfg, load_motions(paths), root / "run", paths), 1)
    out, diffs = export_run(root / "run", out_dir=root / "exported")
    assert max(diffs.values()) < 1e-5
    return out / "policy.onnx"


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """The preset's policy after one iteration, without the gait clock."""
    return _train_and_export(tmp_path_factory.mktemp("policy"), gait_clock_hz=0.0)


@pytest.fixture(scope="session")
def exported_with_clock(tmp_path_factory):
    """The same with a 1.67 Hz gait clock in its observation."""
    return _train_and_export(tmp_path_factory.mktemp("policy_clock"), gait_clock_hz=1.67)


def run_against_sim(policy_path, schedule: str, sim_cfg: SimRobotConfig | None = None, *, startup_s: float = 0.0,
                    at_period=None, log_path=None, qpos=None, **deploy):
    """Runtime (simulated clock) -> lockstep sim robot; returns (summary, cycle records, sim)."""
    policy, robot = load_policy(policy_path)
    sim_cfg = sim_cfg or SimRobotConfig(port=0, lockstep=True)
    cfg = DeployConfig(safety=dataclasses.replace(SafetyConfig(), startup_s=startup_s), sim_clock=True, **deploy)
    commands = ScheduleCommands(parse_schedule(schedule))
    sim, thread = start_in_thread(sim_cfg, qpos)
    sim.at_period.update(at_period or {})
    summary, records = run_on_sim(sim, thread, policy, robot, commands, cfg, log_path)
    assert not thread.is_alive()
    return summary, records, sim
