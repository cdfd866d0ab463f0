"""The shipped policy (policies/solo8_smsl) still gives its figures: its stored 16-agent check is
repeated (equal on the CPU that made it, within sampling error of the 500-agent report anywhere),
and its exported TorchScript and ONNX files give its checkpoint's actions on real observations."""

import dataclasses
import json
import math
import shlex

import numpy as np
import pytest
import torch

from smsl_train.policy_folder import CHECK_AGENTS, POLICY_DIR, check_config, command_overrides, cpu_name

pytestmark = pytest.mark.skipif(not (POLICY_DIR / "config.json").is_file(), reason="no shipped policy folder")


def _flat(report: dict) -> dict:
    return next(s for s in report["survival"] if s["terrain"] == "flat")


def _read(name: str) -> dict:
    return json.loads((POLICY_DIR / name).read_text())


@pytest.fixture(scope="module")
def repeated(tmp_path_factory):
    from smsl_train.eval.evaluate import evaluate_checkpoint

    paths = evaluate_checkpoint(POLICY_DIR, tmp_path_factory.mktemp("check") / "check", check_config(),
                                progress=False)
    return json.loads(paths.json.read_text())


def test_repeated_check_is_within_sampling_error_of_the_report(repeated):
    shipped = _flat(_read("report/report.json"))
    got = _flat(repeated)
    assert got["agents_per_pair"] == CHECK_AGENTS
    assert got["rows_first_skill"] == shipped["rows_first_skill"]
    for row_got, row_ref in zip(got["rate"], shipped["rate"], strict=True):
        for p, p_ref in zip(row_got, row_ref, strict=True):
            # three binomial standard deviations of a 16-agent rate, plus one agent: with p_ref = 1
            # one death in 16 passes, two do not
            bound = 3 * math.sqrt(p_ref * (1 - p_ref) / CHECK_AGENTS) + 1 / CHECK_AGENTS
            assert abs(p - p_ref) <= bound, (got["rate"], shipped["rate"])


def test_repeated_check_equals_the_stored_one_on_the_same_cpu(repeated):
    stored = _read("check/report.json")
    if cpu_name() != _read("shipped.json")["cpu"]:
        pytest.skip(f"another CPU ({cpu_name()}) than the one that stored the check: only the sampling-error test applies")
    assert _flat(repeated)["rate"] == _flat(stored)["rate"]
    assert _flat(repeated)["velocity_abs_error_mps"] == _flat(stored)["velocity_abs_error_mps"]


def test_exported_files_give_the_checkpoint_actions():
    import onnxruntime as ort
    from tensordict import TensorDict

    from smsl_train.env import SkillEnv
    from smsl_train.trainer.export import load_metadata
    from smsl_train.trainer.runner import latest_checkpoint, load_actor, read_run_config

    cfg, _ = read_run_config(POLICY_DIR, need_clips=False)
    env = SkillEnv(dataclasses.replace(cfg.env, num_envs=32))
    checkpoint = latest_checkpoint(POLICY_DIR)
    actor = load_actor(checkpoint, cfg, env)
    obs = env.get_observations()["policy"]
    with torch.no_grad():
        want = actor(TensorDict({actor.obs_groups[0]: obs}, batch_size=[len(obs)])).numpy()
        scripted = torch.jit.load(str(POLICY_DIR / "exported" / "policy.pt"))(obs).numpy()
    session = ort.InferenceSession(str(POLICY_DIR / "exported" / "policy.onnx"), providers=["CPUExecutionProvider"])
    onnx_actions = session.run(["actions"], {"obs": obs.numpy().astype(np.float32)})[0]
    assert np.abs(want).max() > 0.01  # a trained actor moves the joints
    assert np.abs(scripted - want).max() <= 1e-5
    assert np.abs(onnx_actions - want).max() <= 1e-5
    assert load_metadata(POLICY_DIR / "exported" / "policy.onnx")["checkpoint"] == checkpoint.name


def test_folder_is_small():
    size = sum(p.stat().st_size for p in POLICY_DIR.rglob("*") if p.is_file())
    assert size < 10e6, f"{size / 1e6:.1f} MB"


def test_shipped_config_is_the_preset_its_command_names():
    """`make policy` retrains the shipped policy: its config is the named preset's, with the seed
    and the command's --set values."""
    from smsl_train.trainer.config import preset, to_dict, with_overrides
    from smsl_train.trainer.runner import read_run_config

    shipped = _read("shipped.json")
    cfg, _ = read_run_config(POLICY_DIR)
    words = shlex.split(shipped["command"])
    assert words[:2] == ["smsl-train", "train"] and words[words.index("--seed") + 1] == str(shipped["seed"])
    want = with_overrides(dataclasses.replace(preset(shipped["preset"], "cpu"), seed=shipped["seed"]),
                          command_overrides(shipped["command"]))
    got, expected = to_dict(cfg), to_dict(want)
    assert got == expected, {k: (got[k], expected[k]) for k in got if got[k] != expected.get(k)}


@pytest.mark.parametrize("latency_ms, noise", [(0.0, "none"), (10.0, "mild")])
def test_trot_biped_trot_lives_20_s_through_udp(latency_ms, noise):
    """The deployment runtime drives the simulated robot through UDP with the shipped ONNX file
    (the sweep's default schedule: trot 7 s, biped 6 s, trot 7 s; mild: the sweep's mild sensor
    noise, seed 0). The rise stands the robot up, and the run lives by the training episode's
    rule. A closed loop of 20 s through contacts amplifies the last bit of a matrix product, so
    the outcome is asserted on the CPU that shipped the policy; elsewhere the loop must still run
    and trot. The shipped policy lives at 10 ms with mild noise in 4 of 8 noise seeds and at 0 ms
    in 8 of 8, but not at 10 ms without noise (docs/experiments/shipped-policy.md)."""
    from smsl_train.deploy.sweep import run_one

    r = run_one(POLICY_DIR / "exported" / "policy.onnx", latency_ms, noise, seed=0)
    assert r.alive_s >= 7.0 and r.tracking_error["quadruped"] < 0.15, r.row()  # the trot, on any CPU
    if cpu_name() != _read("shipped.json")["cpu"]:
        pytest.skip(f"another CPU ({cpu_name()}): {r.row()}")
    assert r.survived and r.alive_s == pytest.approx(20.0) and r.damping_reason is None, r.row()
    assert r.biped_upright is not None and r.biped_upright >= 0.95, r.row()
