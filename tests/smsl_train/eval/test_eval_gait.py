"""Gait statistics (smsl_train.eval.gait) on contact sequences whose counts are known by hand."""

import numpy as np
import pytest

from smsl_train.env.config import BIPED, QUADRUPED, SKILLS, GoalRewardConfig
from smsl_train.eval.gait import gait_statistics, pattern_name
from smsl_train.eval.rollout import Rollout

DT = 0.02
HL, HR, BOTH = (False, False, True, False), (False, False, False, True), (False, False, True, True)


def rollout(contacts, alive, skill, pitch, front_height):
    n, t = alive.shape
    heights = np.zeros((n, t, 4), dtype=np.float32)
    heights[:, :, :2] = front_height
    zeros = np.zeros((n, t), dtype=np.float32)
    return Rollout(np.full(n, -1), np.full(n, -1), np.full(n, -1), alive, skill, zeros, zeros, contacts, heights,
                   np.full((n, t), pitch, dtype=np.float32), None, np.zeros(0, dtype=np.int64))


def test_alternating_single_support_biped_is_counted_step_by_step():
    # one cycle of 24 steps: 10 on HL alone, 2 on both, 10 on HR alone, 2 on both; 4 cycles
    cycle = [HL] * 10 + [BOTH] * 2 + [HR] * 10 + [BOTH] * 2
    walker = np.array(cycle * 4)  # (96, 4)
    stander = np.array([BOTH] * 96)
    contacts = np.stack([walker, stander, walker])
    alive = np.ones((3, 96), dtype=bool)
    alive[2] = False  # a dead agent counts nowhere
    skill = np.full((3, 96), BIPED, dtype=np.int8)
    cfg = GoalRewardConfig()
    stats = gait_statistics(rollout(contacts, alive, skill, 1.5, 0.2), np.ones(96, dtype=bool),
                            [cfg.biped_gaits, cfg.quad_gaits], SKILLS, DT, 1.0, 0.08)
    b = stats["biped"]
    assert b.agent_steps == 192
    assert b.upright_fraction == 1.0
    # HL touches in 14 of every 24 walker steps and always for the stander
    assert b.duty_factor == pytest.approx((0.0, 0.0, (56 + 96) / 192, (56 + 96) / 192))
    # the walker lands HR at 10, 34, 58, 82 and HL at 22, 46, 70, 94: 4 each in 2 x 1.92 s
    assert b.touchdowns_per_s == pytest.approx((0.0, 0.0, 4 / 3.84, 4 / 3.84))
    assert b.pattern_fraction == pytest.approx((40 / 192, 40 / 192))
    # HL -> HR at 12, 36, 60, 84 and HR -> HL at 24, 48, 72: double support does not end a phase
    assert b.phase_switches_per_s == pytest.approx(7 / 3.84)
    assert stats["quadruped"].agent_steps == 0 and np.isnan(stats["quadruped"].upright_fraction)
    assert [pattern_name(p) for p in b.patterns] == ["HL", "HR"] and pattern_name((False,) * 4) == "none"
    assert b.to_json()["pattern_fraction"] == {"HL": pytest.approx(40 / 192), "HR": pytest.approx(40 / 192)}


def test_steps_outside_the_steady_window_or_not_upright_are_left_out():
    trot_a, trot_b = (True, False, False, True), (False, True, True, False)
    contacts = np.array([[trot_a, trot_b] * 10])  # a switch every step
    alive = np.ones((1, 20), dtype=bool)
    skill = np.full((1, 20), QUADRUPED, dtype=np.int8)
    steady = np.arange(20) >= 10  # the first 10 steps settle
    cfg = GoalRewardConfig()
    stats = gait_statistics(rollout(contacts, alive, skill, 0.0, 0.0), steady, [cfg.biped_gaits, cfg.quad_gaits],
                            SKILLS, DT, 1.0, 0.08)
    q = stats["quadruped"]
    assert q.agent_steps == 10 and q.upright_fraction == 0.0  # level body, front feet down
    assert q.pattern_fraction == pytest.approx((0.5, 0.5))
    assert q.phase_switches_per_s == pytest.approx(9 / 0.2)  # step 10 starts the phase afresh
    assert q.duty_factor == pytest.approx((0.5, 0.5, 0.5, 0.5))
    # landings need the step before counted too: FL at 12..18 (4), FR at 11..19 (5)
    assert q.touchdowns_per_s == pytest.approx((4 / 0.2, 5 / 0.2, 5 / 0.2, 4 / 0.2))
