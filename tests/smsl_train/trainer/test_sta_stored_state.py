"""StaConfig.stored_state: "next" keeps s_{t+1} (the state whose value eq. 7 holds), "current"
keeps s_t (the state the step started from: the previous step's end or a reset's start)."""

import dataclasses

import pytest
import torch
from train_helpers import synthetic_motions

from dataset_tools.files import InputError
from smsl_train.env.config import CommandConfig
from smsl_train.env.resets import ResetStates
from smsl_train.trainer.config import preset, with_overrides
from smsl_train.trainer.runner import build_runner
from smsl_train.trainer.sta import FIELDS, RolloutStates


def _state(value: float, n: int = 2) -> tuple[ResetStates, torch.Tensor]:
    """Every field of n states filled with value + row / 10 (base position too)."""
    rows = torch.arange(n, dtype=torch.float32)[:, None] / 10 + value
    state = ResetStates(rows.repeat(1, 8), rows.repeat(1, 4), rows.repeat(1, 8), rows.repeat(1, 3), rows.repeat(1, 3))
    return state, rows.repeat(1, 3)


def _extras(value: float) -> dict:
    state, base_pos = _state(value)
    return {"state": state, "base_pos": base_pos, "skill": torch.tensor([1, 0]), "velocity_command": torch.zeros(2),
            "goal_paid": torch.zeros(2)}


def _record(stored_state: str) -> RolloutStates:
    """Three steps of 2 envs reaching states 1, 2, 3; env 0 resets after step 1 into state 9."""
    rollout = RolloutStates(3, 2, 8, stored_state=stored_state)
    rollout.begin(*_state(0.0))
    for step, value in enumerate((1.0, 2.0, 3.0)):
        dones = torch.tensor([step == 1, False])
        reset = _state(9.0)
        restarts = (torch.tensor([0]), ResetStates(*(t[:1] for t in dataclasses.astuple(reset[0]))), reset[1][:1])
        rollout.write(step, _extras(value), dones, restarts if step == 1 else None)
    return rollout


def test_each_reading_stores_the_state_it_says():
    nxt, cur = _record("next"), _record("current")
    offset = torch.tensor([0.0, 0.1])
    for name in FIELDS:
        first = lambda data: data[:, :, 0]  # noqa: E731 (every column of a row holds the same value)
        torch.testing.assert_close(first(nxt.data[name]), torch.tensor([1.0, 2.0, 3.0])[:, None] + offset)
        # s_t: the start (0), step 0's end (1), then env 0's reset state (9) and env 1's step-1 end (2)
        torch.testing.assert_close(first(cur.data[name]), torch.tensor([[0.0, 0.1], [1.0, 1.1], [9.0, 2.1]]))
    assert torch.equal(nxt.valid, cur.valid) and not cur.valid[1, 0]  # the episode end is left out either way
    with pytest.raises(InputError, match="stored_state"):
        RolloutStates(1, 1, 8, stored_state="previous")


def test_stored_state_is_set_from_the_command_line_and_checked():
    assert preset().sta.stored_state == "next"
    assert with_overrides(preset(), ["sta.stored_state=current"]).sta.stored_state == "current"
    with pytest.raises(InputError, match="--set sta.stored_state=s_t: sta.stored_state must be 'next' or 'current'"):
        with_overrides(preset(), ["sta.stored_state=s_t"])


@pytest.fixture(scope="module")
def motions(tmp_path_factory):
    return synthetic_motions(tmp_path_factory.mktemp("clips"))


@pytest.mark.parametrize("stored_state", ["next", "current"])
def test_the_rollout_record_holds_the_observed_joint_positions(motions, stored_state):
    cfg = preset("smsl", "cpu")
    env = dataclasses.replace(cfg.env, num_envs=4, commands=CommandConfig(episode_steps=5, switch_step=2))
    cfg = dataclasses.replace(cfg, env=env, sta=dataclasses.replace(cfg.sta, stored_state=stored_state))
    runner = build_runner(cfg, motions)
    alg, obs = runner.alg, runner.env.get_observations()
    expected, resets = [], 0
    with torch.inference_mode():
        for _ in range(12):  # time-outs at step 5 and 10: resets inside the rollout
            actions = alg.act(obs)
            s = alg.transition.observations["amp"].clone()  # joint positions at the step's start
            obs, rewards, dones, extras = runner.env.step(actions)
            expected.append(s if stored_state == "current" else extras["next_obs"]["amp"].clone())
            resets += int(dones.sum())
            alg.process_env_step(obs, rewards, dones, extras)
    assert resets >= 8
    stored = alg.rollout_states.data["joint_pos"][:12]
    torch.testing.assert_close(stored, torch.stack(expected), rtol=0, atol=1e-6)
