"""The MJX backend on JAX-CPU against the mujoco.batch backend: the same physics from the same
states (clip frames placed as the env's resets place them), a 2-iteration training on MJX that
`smsl-train eval` reads, and the one-line errors of its options. Skipped without jax/mujoco-mjx.

Every function here uses 8 environments, so each compiled MJX function is built once per
session (and read from JAX's persistent cache on later runs)."""

import contextlib
import io
import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import REPO

pytest.importorskip("jax")
pytest.importorskip("mujoco.mjx")

import robots  # noqa: E402
from dataset_tools.files import InputError  # noqa: E402
from smsl_train.cli import main as cli_main  # noqa: E402
from smsl_train.env.backend import MujocoBatchBackend  # noqa: E402
from smsl_train.env.backend_mjx import MjxBackend  # noqa: E402
from smsl_train.env.backends import check_backend, check_jax_device  # noqa: E402
from smsl_train.env.config import ResetConfig  # noqa: E402
from smsl_train.env.resets import ExpertResetSource, ResetManager  # noqa: E402
from smsl_train.trainer.runner import find_motions, load_motions  # noqa: E402

N = 8
STATES = 64  # clip states of the one-step test (1,000 measured once: docs/gpu.md)
ROLLOUT_STEPS = 50
# Measured over 64 starts (docs/gpu.md): the largest gap of a rollout under the same targets is
# 2.5e-3 rad / 1.4e-4 m after 10 policy steps; then contact amplifies float32 rounding (the
# trajectories part after ~0.3 s): after 50 steps the median start is 3.3e-2 rad / 3.1e-3 m
# apart and the worst 0.49 rad / 0.06 m. The bounds are those figures with a margin.
EARLY_STEPS, EARLY_JOINT_BOUND, EARLY_BASE_BOUND = 10, 1e-2, 1e-3  # rad, m: every start
LATE_MEDIAN_JOINT_BOUND, LATE_MEDIAN_BASE_BOUND = 0.1, 0.01  # rad, m: median start after 50 steps
LATE_JOINT_BOUND, LATE_BASE_BOUND = 0.8, 0.15  # rad, m: every start after 50 steps

@pytest.fixture(scope="module")
def robot():
    return robots.load("solo8")


@pytest.fixture(scope="module")
def pair(robot):
    """(cpu, mjx) backends of N flat-terrain simulations, and the env's reset machinery."""
    motions = load_motions(find_motions(REPO / "motions"))
    resets = ResetManager(ResetConfig(), robot, ExpertResetSource(motions, robot))
    return MujocoBatchBackend(robot, N, "flat", nthread=1), MjxBackend(robot, N, "flat", "cpu"), resets


def place_clip_states(cpu, mjx_backend, resets, generator, skills):
    """Clip frames put on the CPU backend as the env's resets do, copied into the MJX backend."""
    ids = torch.arange(N)
    resets.apply(cpu, ids, resets.expert.sample(skills, generator), generator, None)
    mjx_backend.set_state(ids, cpu.qpos.clone(), cpu.qvel.clone())
    mjx_backend.forward(ids)


def gaps(cpu, mjx_backend):
    """(joint rad, base position m) largest absolute differences of each simulation."""
    a, b = cpu.qpos.numpy(), mjx_backend.qpos.double().numpy()
    return np.abs(a[:, 7:] - b[:, 7:]).max(-1), np.abs(a[:, :3] - b[:, :3]).max(-1)


def test_reset_state_and_derived_quantities_are_copied(pair):
    cpu, mjx_backend, resets = pair
    g = torch.Generator().manual_seed(1)
    place_clip_states(cpu, mjx_backend, resets, g, torch.randint(2, (N,), generator=g))
    np.testing.assert_allclose(mjx_backend.qpos.double().numpy(), cpu.qpos.numpy(), atol=1e-6)
    np.testing.assert_allclose(mjx_backend.foot_pos.double().numpy(), cpu.foot_pos.numpy(), atol=1e-6)
    # the lowest foot of every simulation is 1 um above the flat ground, as the rule says
    lowest = mjx_backend.foot_pos[..., 2].min(-1).values.double() - robots.load("solo8").foot_radius
    np.testing.assert_allclose(lowest.numpy(), ResetConfig().ground_clearance, atol=1e-6)


def test_one_policy_step_matches_mujoco_batch_from_clip_states(pair, robot):
    cpu, mjx_backend, resets = pair
    g = torch.Generator().manual_seed(0)
    default = torch.as_tensor(robot.default_pose)
    worst = np.zeros(2)
    touched = 0
    for _ in range(STATES // N):
        place_clip_states(cpu, mjx_backend, resets, g, torch.randint(2, (N,), generator=g))
        targets = default + 0.5 * (2 * torch.rand(N, robot.num_joints, generator=g) - 1)
        cpu.set_targets(targets)
        mjx_backend.set_targets(targets)
        assert not cpu.step().any() and not mjx_backend.step().any()
        worst = np.maximum(worst, [g.max() for g in gaps(cpu, mjx_backend)])
        touched += int((cpu.foot_force > 1.0).any(-1).sum())
    assert touched >= STATES // 2  # the steps are contact steps: most simulations land a foot
    assert worst[0] < 1e-4, f"joints {worst[0]:.2e} rad"
    assert worst[1] < 1e-4, f"base {worst[1]:.2e} m"


def test_rollout_under_the_same_targets_stays_within_the_measured_bound(pair, robot):
    cpu, mjx_backend, resets = pair
    g = torch.Generator().manual_seed(2)
    place_clip_states(cpu, mjx_backend, resets, g, torch.ones(N, dtype=torch.long))
    default = torch.as_tensor(robot.default_pose)
    phase = torch.rand(N, robot.num_joints, generator=g) * 2 * torch.pi
    joint, base = np.zeros(N), np.zeros(N)
    for k in range(ROLLOUT_STEPS):
        targets = default + 0.3 * torch.sin(2 * torch.pi * 1.5 * 0.02 * k + phase)  # a 1.5 Hz leg swing
        cpu.set_targets(targets)
        mjx_backend.set_targets(targets)
        assert not cpu.step().any() and not mjx_backend.step().any()
        j, b = gaps(cpu, mjx_backend)
        joint, base = np.maximum(joint, j), np.maximum(base, b)
        if k + 1 == EARLY_STEPS:
            assert joint.max() < EARLY_JOINT_BOUND and base.max() < EARLY_BASE_BOUND, (joint, base)
    assert np.median(joint) < LATE_MEDIAN_JOINT_BOUND and np.median(base) < LATE_MEDIAN_BASE_BOUND, (joint, base)
    assert joint.max() < LATE_JOINT_BOUND and base.max() < LATE_BASE_BOUND, (joint, base)


def test_a_failed_simulation_is_reported_and_put_back_to_the_defaults(pair, robot):
    _, mjx_backend, _ = pair
    ids = torch.arange(N)
    qpos, qvel = mjx_backend.qpos.double().clone(), mjx_backend.qvel.double().clone()
    qvel[3] = float("nan")
    mjx_backend.set_state(ids, qpos, qvel)
    failed = mjx_backend.step()
    assert failed.tolist() == [i == 3 for i in range(N)]
    assert torch.isfinite(mjx_backend.qpos).all() and torch.isfinite(mjx_backend.qvel).all()
    np.testing.assert_allclose(mjx_backend.qpos[3].double().numpy(), mjx_backend.model.qpos0, atol=1e-6)


def test_cli_trains_two_iterations_on_mjx_and_eval_reads_the_checkpoint(tmp_path):
    run = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli_main(["train", "--backend", "mjx", "--device", "cpu", "--motions", str(REPO / "motions"),
                       "--num-envs", str(N), "--iterations", "2", "--out", str(run), "--save-interval", "1"])
    assert rc == 0 and (run / "model_1.pt").is_file()
    out = tmp_path / "report"
    with contextlib.redirect_stdout(io.StringIO()) as text, contextlib.redirect_stderr(io.StringIO()):
        rc = cli_main(["eval", str(run), "--out", str(out), "--agents", "2", "--steps", "20", "--switch-step", "10",
                       "--dtw-agents", "2", "--dtw-steps", "20", "--tsne-agents", "0", "--terrains", "flat"])
    assert rc == 0 and str(out / "report.json") in text.getvalue()
    assert json.loads((out / "report.json").read_text())["info"]["iteration"] == 1  # model_1.pt, the newest
    data = json.loads((run / "config.json").read_text())
    assert data["train"]["env"]["backend"] == "mjx" and data["train"]["env"]["device"] == "cpu"


def one_line_error(args, capsys):
    rc = cli_main(args)
    err = capsys.readouterr().err
    return rc, err


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA GPU is present")
def test_device_cuda_without_a_gpu_is_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    rc, err = one_line_error(["train", "--device", "cuda", "--motions", str(REPO / "motions"), "--out", str(run)],
                             capsys)
    assert rc == 2 and "--device" in err and "no CUDA GPU" in err and len(err.strip().splitlines()) == 1
    assert not run.exists()


def test_jax_without_the_gpu_plugin_is_one_line():
    import jax

    if any(d.platform == "gpu" for d in jax.devices()):
        pytest.skip("this JAX has a GPU")
    with pytest.raises(InputError) as info:
        check_jax_device("cuda")
    assert "--device" in str(info.value) and "GPU plugin" in str(info.value)
    assert len(str(info.value).splitlines()) == 1


def test_cpu_backend_on_cuda_and_rough_terrain_on_mjx_are_refused(tmp_path, capsys):
    with pytest.raises(InputError, match="runs on the CPU only"):
        check_backend("cpu", "cuda")
    rc, err = one_line_error(["train", "--backend", "mjx", "--set", "env.terrain=rough", "--motions",
                              str(REPO / "motions"), "--out", str(tmp_path / "run")], capsys)
    assert rc == 2 and "rough terrain needs --backend cpu" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_mjx_without_jax_installed_is_one_line(tmp_path):
    """A Python where jax cannot be imported (as after a plain `pip install smsl`)."""
    code = ("import sys; sys.modules['jax'] = None; from smsl_train.cli import main; "
            f"sys.exit(main(['train', '--backend', 'mjx', '--out', {str(tmp_path / 'run')!r}]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "--backend" in done.stderr and "smsl[gpu]" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
