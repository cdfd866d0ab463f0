"""The quadruped's ACSM score (eq. 6) on goal rewards the env's code computes: a trot at its
optimum scores 1, flight phases (eq. 10's mean over four lifted feet) would pass it, and the
score is capped at 1."""

import math

import torch
from env_helpers import constructed_state

from smsl_train.env.config import BIPED, QUADRUPED, GoalRewardConfig
from smsl_train.env.rewards import GoalRewards, optimal_goal_rewards
from smsl_train.trainer.acsm import ACSMSampler

CFG = GoalRewardConfig()
DT = 0.02
H = CFG.foot_lift_target  # m, eq. 10's h*
A = [True, False, False, True]  # the trot's diagonal pairs (FL + HR, FR + HL)
B = [False, True, True, False]
FLIGHT = [False] * 4
C_V = 0.3  # m/s, tracked exactly


def _mean_goal(frames) -> float:
    """Mean quadruped r^G per step over contact frames, swing feet at h*, stance feet at 0."""
    rewards = GoalRewards(1, CFG, DT, torch.device("cpu"))
    total = 0.0
    for contact in frames:
        c = torch.tensor([contact])
        state = constructed_state(foot_contact=c, foot_height=torch.where(c, 0.0, H).float(),
                                  forward_velocity=torch.tensor([C_V]))
        total += float(rewards.compute(state, torch.tensor([QUADRUPED]), torch.tensor([C_V]))["goal"][0])
    return total / len(frames)


def _score(mean_goal: float) -> tuple[float, float]:
    """(the unclipped ratio to r*_Q, ACSM's score) after one rollout at this mean."""
    optimal = optimal_goal_rewards(CFG, DT)
    acsm = ACSMSampler(optimal)
    acsm.record(torch.tensor([mean_goal, 1.0]), torch.tensor([QUADRUPED, BIPED]))
    acsm.update()
    return mean_goal / float(optimal[QUADRUPED]), float(acsm.score[QUADRUPED])


def test_the_trot_at_t_star_scores_one_and_no_more():
    optimal = float(optimal_goal_rewards(CFG, DT)[QUADRUPED])
    assert math.isclose(optimal, 0.1 + (2 * math.exp(-H / CFG.sigma_foot_lift) + 2) / 4 + 1.0, rel_tol=1e-6)
    trot = ([A] * 15 + [B] * 15) * 20  # phases of t* = 0.3 s
    ratio, score = _score(_mean_goal(trot))
    assert 0.99 < ratio <= 1.0 + 1e-6  # the first phase pays at its end: just under 1
    assert math.isclose(score, ratio, rel_tol=1e-6)


def test_flight_phases_would_pass_the_optimum_and_the_score_is_capped():
    hover = _mean_goal([FLIGHT] * 50)  # all four feet at h*: eq. 10 pays 1.0, the trot's pattern 0.65
    assert math.isclose(hover, 1.0 + 1.0, rel_tol=1e-6)
    ratio, score = _score(hover)
    assert ratio > 1.14 and score == 1.0
    running = ([A] * 15 + [FLIGHT] * 5 + [B] * 15 + [FLIGHT] * 5) * 20  # a trot with flight phases
    ratio, score = _score(_mean_goal(running))
    assert ratio > 1.03 and score == 1.0
    half, score = _score(0.5 * float(optimal_goal_rewards(CFG, DT)[QUADRUPED]))
    assert math.isclose(score, 0.5, rel_tol=1e-6)  # below the optimum the score is the ratio
