"""Expert resets without a policy (smsl_train.env.reset_hold, ``smsl-train reset-hold``): the
shipped clips' frames are states the robot can stand in."""

import numpy as np
import pytest
from conftest import REPO

from dataset_tools import load_clip
from dataset_tools.files import InputError
from smsl_train.cli import main
from smsl_train.env import ExpertMotion
from smsl_train.env.reset_hold import expert_reset_hold

MOTIONS = REPO / "motions"


def _motion(name):
    return [ExpertMotion.from_clip(load_clip(MOTIONS / f"{name}.mcap"))]


def test_biped_frames_stand_while_held_and_fall_at_once_under_zero_action():
    biped = _motion("biped_walk")
    # Zero action = PD target at the default pose: the hind legs fold to the quadruped stance
    # and the upright robot falls onto its legs within a fraction of a second.
    zero = expert_reset_hold(biped, "biped", "zero", num_envs=8, duration_s=1.0)
    assert zero.seconds.max() < 0.3 and not zero.up.any()
    assert set(zero.feet_down.tolist()) <= {1, 2}  # the biped's frames stand on one or both hind feet
    # Holding the frame's own pose: the CoM is over the feet, so the robot stays up until the
    # inverted pendulum on its point feet tips over (time constant sqrt(0.43 m / g) = 0.21 s: ~1 s
    # from a few mm off balance). The clip this replaced, 8-15 cm off balance, was down after
    # 0.22 s at the latest.
    hold = expert_reset_hold(biped, "biped", "hold", num_envs=8, duration_s=1.0)
    assert hold.seconds.min() > 0.5 and np.median(hold.seconds) > 0.7
    # The quadruped's default pose is a stand: a trot frame under zero action stays up.
    trot = expert_reset_hold(_motion("trot_forward"), "quadruped", "zero", num_envs=4, duration_s=1.0)
    assert trot.up.all()


def test_reset_hold_cli_prints_both_modes_and_rejects_bad_input(tmp_path, capsys):
    assert main(["reset-hold", str(MOTIONS / "biped_walk.mcap"), "--num-envs", "4", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in out] == ["reset-hold zero", "reset-hold hold"]
    assert "up after 0.2 s" in out[0]
    assert main(["reset-hold", str(tmp_path / "missing.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("smsl-train: error:") and "missing.mcap" in err and "\n" not in err
    with pytest.raises(InputError, match="unknown mode"):
        expert_reset_hold(_motion("biped_walk"), "biped", "wave")
