"""The env with rsl-rl's OnPolicyRunner, the MP4 renderer, the terrain height and the benchmark."""

import re
import subprocess
import sys

import cv2
import mujoco
import numpy as np
import torch
from conftest import REPO
from rsl_rl.runners import OnPolicyRunner
from train_helpers import MemoryWriter

from smsl_train.env import EnvConfig, SkillEnv
from smsl_train.env.backend import build_env_model
from smsl_train.env.config import CommandConfig
from smsl_train.env.render import record

LINE = re.compile(r"^[\w.-]+: [\d,.]+ [\w/%]+ \(reference: .+\)$")


def train_cfg():
    return {
        "num_steps_per_env": 8,
        "save_interval": 100,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "logger": {"class_name": MemoryWriter},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 2, "num_mini_batches": 2, "learning_rate": 1e-3},
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [32, 32],
            "activation": "elu",
            "obs_normalization": True,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu", "obs_normalization": True},
    }


def test_two_iterations_of_rsl_rl_on_policy_runner(tmp_path):
    env = SkillEnv(EnvConfig(num_envs=16, seed=0, commands=CommandConfig(episode_steps=12, switch_step=6)))
    runner = OnPolicyRunner(env, train_cfg(), log_dir=str(tmp_path), device="cpu")
    runner.learn(num_learning_iterations=2)
    assert runner.current_learning_iteration == 1
    logged = MemoryWriter.scalars
    for tag in ("/goal/quad_velocity", "/goal/biped_base_height", "/goal/quad_gait", "/termination/contact"):
        assert len(logged[tag]) == 2 and np.isfinite(logged[tag]).all(), tag
    assert len(logged["Train/mean_reward"]) >= 1  # episodes of 12 steps ended within 16 steps
    assert list(tmp_path.glob("model_*.pt"))
    policy = runner.get_inference_policy()
    with torch.inference_mode():
        actions = policy(env.get_observations())
    assert actions.shape == (16, 8) and torch.isfinite(actions).all()


def test_rough_terrain_height_matches_mujoco_ray_casts(solo8):
    model = build_env_model(solo8, "rough")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    env_terrain = SkillEnv(EnvConfig(num_envs=1, terrain="rough")).backend.terrain
    rng = np.random.default_rng(1)
    xy = rng.uniform(-4.9, 4.9, (100, 2))
    ray = []
    geomid = np.zeros(1, np.int32)
    for x, y in xy:
        dist = mujoco.mj_ray(model, data, np.array([x, y, 1.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
        ray.append(1.0 - dist)
    ours = env_terrain(torch.as_tensor(xy)).numpy()
    np.testing.assert_allclose(ours, ray, atol=1e-5)
    assert np.ptp(ray) > 0.02  # it is rough


def test_render_two_environments_to_mp4(tmp_path):
    env = SkillEnv(EnvConfig(num_envs=3, seed=0))
    path = record(
        env,
        lambda obs: torch.zeros(3, 8),
        steps=4,
        path=tmp_path / "clip.mp4",
        env_ids=[0, 2],
        width=160,
        height=120,
        progress=False,
    )
    assert path.is_file() and not list(tmp_path.glob(".*partial*"))
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 5 and frames[0].shape == (120, 320, 3)
    assert frames[0].std() > 5  # a scene, not a blank frame


def test_env_benchmark_runs_and_reports_its_reference():
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_env.py"), "--envs", "64", "--steps", "5", "--repeats", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 2 and all(LINE.match(line) for line in lines), lines
    assert "raw physics" in lines[0]
