"""Each goal-reward term against a hand computation on constructed states (eqs. 9-18, Table 2)."""

import math

import mujoco
import numpy as np
import pytest
import torch
from env_helpers import constructed_state

from dataset_tools.files import InputError
from smsl_train.env import BIPED, QUADRUPED, EnvConfig, SkillEnv
from smsl_train.env.config import GoalRewardConfig
from smsl_train.env.rewards import GaitPhaseTracker, GoalRewards, pitch_factor
from smsl_train.env.rotations import quat_mul
from smsl_train.env.state import RobotState

CFG = GoalRewardConfig()
DT = 0.02
A = [True, False, False, True]  # quadruped gait one: FL + HR
B = [False, True, True, False]  # quadruped gait two: FR + HL
ALL = [True, True, True, True]


def run_tracker(sequence):
    tracker = GaitPhaseTracker(1, CFG.quad_gaits, DT, torch.device("cpu"))
    out = []
    for contacts in sequence:
        t_g, t_e = tracker.update(torch.tensor([contacts]), CFG.gait_max_duration)
        out.append((float(t_g[0]), float(t_e[0])))
    return out


def test_gait_phases_reward_the_ended_phase_once_with_its_asymmetry():
    seq = [A] * 5 + [ALL] * 2 + [B] * 10 + [A] * 3 + [B]
    out = run_tracker(seq)
    transitions = {k: v for k, v in enumerate(out) if v != (0.0, 0.0)}
    assert sorted(transitions) == [7, 17, 20]  # B entered, A entered, B entered
    # 1st transition: A held 5 steps (0.10 s; double support does not count), no phase before it
    assert transitions[7] == pytest.approx((0.10, 0.0), abs=1e-6)
    # 2nd: B held 10 steps = 0.20 s, asymmetry |0.20 - 0.10|
    assert transitions[17] == pytest.approx((0.20, 0.10), abs=1e-6)
    # 3rd: A held 3 steps = 0.06 s, asymmetry |0.06 - 0.20|
    assert transitions[20] == pytest.approx((0.06, 0.14), abs=1e-6)


def test_gait_phase_duration_is_capped_at_t_star():
    out = run_tracker([A] * 30 + [B] * 2 + [A])
    assert out[30] == pytest.approx((0.3, 0.0), abs=1e-6)  # 0.6 s held, capped at t* = 0.3 s
    assert out[32] == pytest.approx((0.04, 0.26), abs=1e-6)  # |min(0.04, .3) - min(0.6, .3)|


def compute(state, skill, c_v, rewards=None):
    rewards = rewards or GoalRewards(state.joint_pos.shape[0], CFG, DT, torch.device("cpu"))
    return rewards.compute(state, torch.tensor([skill]), torch.tensor([c_v]))


def test_quadruped_terms_equal_hand_computation():
    heights = torch.tensor([[0.03, 0.0, 0.055, 0.03]])
    state = constructed_state(foot_height=heights, forward_velocity=torch.tensor([0.2]))
    terms = compute(state, QUADRUPED, 0.3)
    foot_lift = (1 + math.exp(-0.03 / 0.025) + math.exp(-0.025 / 0.025) + 1) / 4  # eq. 10, mean of feet
    velocity = math.exp(-abs(0.3 - 0.2) / 0.25)  # eq. 11
    assert float(terms["quad_foot_lift"]) == pytest.approx(foot_lift, rel=1e-6)
    assert float(terms["quad_velocity"]) == pytest.approx(velocity, rel=1e-6)
    assert float(terms["quad_gait"]) == 0.0  # no gait transition in one step
    assert float(terms["quadruped"]) == pytest.approx(foot_lift + velocity, rel=1e-6)
    assert float(terms["goal"]) == pytest.approx(foot_lift + velocity, rel=1e-6)
    for name in ("biped_gait", "biped_velocity", "biped_base_height", "biped"):
        assert float(terms[name]) == 0.0  # the other skill's terms are off


def test_quadruped_gait_term_is_weighted_duration_minus_asymmetry():
    rewards = GoalRewards(1, CFG, DT, torch.device("cpu"))
    seq = [A] * 5 + [B] * 10 + [A]
    values = [
        float(compute(constructed_state(foot_contact=torch.tensor([c])), QUADRUPED, 0.0, rewards)["quad_gait"])
        for c in seq
    ]
    assert values[5] == pytest.approx(5.0 * 0.10, abs=1e-5)  # w^Q_gait t^g - t^e (no previous phase)
    assert values[15] == pytest.approx(5.0 * 0.20 - 0.10, abs=1e-5)
    assert sum(values) == pytest.approx(values[5] + values[15], abs=1e-6)


def gait_pay_per_second(cfg, skill, phase_steps, patterns, seconds=6.0):
    """Mean gait term per second of a robot alternating ``patterns`` every ``phase_steps`` steps."""
    rewards = GoalRewards(1, cfg, DT, torch.device("cpu"))
    name = "quad_gait" if skill == QUADRUPED else "biped_gait"
    steps = round(seconds / DT)
    seq = [patterns[(k // phase_steps) % 2] for k in range(steps)]
    total = 0.0
    for contacts in seq:
        total += float(compute(constructed_state(foot_contact=torch.tensor([contacts])), skill, 0.0, rewards)[name])
    return total / seconds


@pytest.mark.parametrize("phase_steps", [2, 5, 10, 15, 30])
def test_gait_ramp_pays_phases_of_t_star_best(phase_steps):
    """Eq. 9 pays every cadence with phases up to t* (15 steps) the same per second; the ramp pays
    t / t* of that, so phases of exactly t* earn the most; longer phases are capped either way."""
    t = phase_steps * DT
    ramp = GoalRewardConfig(gait_ramp=(False, True))  # SKILLS order: biped, quadruped
    # phases after the first are equally long (t^e = 0): w t per phase of t, minus the first
    # phase's missing pay, so compare against the same count of ended phases
    ended = (round(6.0 / DT) - 1) // phase_steps
    capped = min(t, CFG.gait_max_duration)
    assert gait_pay_per_second(CFG, QUADRUPED, phase_steps, (A, B)) == pytest.approx(
        5.0 * capped * ended / 6.0, rel=1e-4)
    assert gait_pay_per_second(ramp, QUADRUPED, phase_steps, (A, B)) == pytest.approx(
        5.0 * capped**2 / CFG.gait_max_duration * ended / 6.0, rel=1e-4)
    # the biped's gait is not ramped in this config
    biped = ([False, False, True, False], [False, False, False, True])
    assert gait_pay_per_second(ramp, BIPED, phase_steps, biped) == pytest.approx(
        gait_pay_per_second(CFG, BIPED, phase_steps, biped), rel=1e-6)


def test_gait_ramp_needs_one_entry_per_skill():
    with pytest.raises(InputError, match="gait_ramp"):
        GoalRewards(1, GoalRewardConfig(gait_ramp=(True,)), DT, torch.device("cpu"))


def test_biped_terms_equal_hand_computation():
    # front feet 0.30 m and 0.26 m up, body vertical nose-up: every threshold of eq. 13 is met
    heights = torch.tensor([[0.30, 0.26, 0.0, 0.0]])
    state = constructed_state(
        foot_height=heights,
        pitch=torch.tensor([math.pi / 2]),
        forward_velocity=torch.tensor([-0.2]),
        base_height=torch.tensor([0.40]),
    )
    terms = compute(state, BIPED, 0.3)
    lam = math.exp(-abs(math.pi / 2 - (2 * math.pi - 4.71)) / 1.0)  # eq. 14
    ffh = 0.1 + 0.3 + 0.6 + 1.0 * lam  # eq. 13
    velocity = math.exp(-abs(-abs(0.3) - (-0.2)) / 0.25)  # eq. 16: target -|c_v|
    base = math.exp(-abs(0.40 - 0.45) / 0.1)  # eq. 17
    assert float(terms["biped_front_feet_height"]) == pytest.approx(4.0 * ffh, rel=1e-6)
    assert float(terms["biped_gait"]) == pytest.approx(4.0 * ffh, rel=1e-6)  # eq. 15, no gait transition
    assert float(terms["biped_velocity"]) == pytest.approx(velocity, rel=1e-6)
    assert float(terms["biped_base_height"]) == pytest.approx(base, rel=1e-6)
    assert float(terms["biped"]) == pytest.approx(4.0 * ffh + velocity + base, rel=1e-6)
    assert float(terms["quadruped"]) == 0.0
    # the biped's omega^v is its own knob; the quadruped's eq. 11 keeps omega^v
    heavy = GoalRewards(1, GoalRewardConfig(w_biped_velocity=4.0), DT, torch.device("cpu"))
    assert float(compute(state, BIPED, 0.3, heavy)["biped_velocity"]) == pytest.approx(4.0 * velocity, rel=1e-6)
    assert float(compute(state, QUADRUPED, -0.2, heavy)["quad_velocity"]) == pytest.approx(1.0, rel=1e-6)
    # upright_only: eq. 16 pays while both front feet pass eq. 13's top threshold (0.25 m), else 0
    gated = GoalRewardConfig(biped_velocity_upright_only=True)
    assert float(compute(state, BIPED, 0.3, GoalRewards(1, gated, DT, torch.device("cpu")))["biped_velocity"]) == (
        pytest.approx(velocity, rel=1e-6)
    )
    low = constructed_state(foot_height=torch.tensor([[0.30, 0.24, 0.0, 0.0]]), pitch=torch.tensor([math.pi / 2]),
                            forward_velocity=torch.tensor([-0.2]), base_height=torch.tensor([0.40]))
    assert float(compute(low, BIPED, 0.3, GoalRewards(1, gated, DT, torch.device("cpu")))["biped_velocity"]) == 0.0
    assert float(compute(low, BIPED, 0.3)["biped_velocity"]) == pytest.approx(velocity, rel=1e-6)  # the paper's


@pytest.mark.parametrize(
    "front, expected",
    [
        ((0.01, 0.30), 0.0),
        ((0.02, 0.30), 0.1),
        ((0.10, 0.09), 0.4),
        ((0.20, 0.17), 1.0),
    ],
)
def test_front_feet_thresholds_need_both_feet(front, expected):
    state = constructed_state(foot_height=torch.tensor([[*front, 0.0, 0.0]]))
    terms = compute(state, BIPED, 0.0)
    assert float(terms["biped_front_feet_height"]) == pytest.approx(4.0 * expected, rel=1e-6)


def isaac_pitch(q_wxyz: np.ndarray) -> float:
    """Isaac Gym's get_euler_xyz pitch, wrapped to [0, 2 pi) (the paper's theta_pitch)."""
    w, x, y, z = q_wxyz
    sinp = 2.0 * (w * y - z * x)
    pitch = math.copysign(math.pi / 2, sinp) if abs(sinp) >= 1 else math.asin(sinp)
    return pitch % (2 * math.pi)


def test_pitch_factor_equals_the_papers_formula_for_nose_up_poses(solo8):
    """lambda_pitch from our continuous pitch equals eq. 14 on Isaac's wrapped pitch (any yaw)."""
    model = SkillEnv(EnvConfig(num_envs=1)).backend.model
    rng = np.random.default_rng(0)
    for _ in range(50):
        alpha = -rng.uniform(0.05, math.pi - 0.05)  # about y, negative = nose up (up to past vertical)
        yaw = rng.uniform(-math.pi, math.pi)
        q = quat_mul(
            torch.tensor([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], dtype=torch.float64),
            torch.tensor([math.cos(alpha / 2), 0, math.sin(alpha / 2), 0], dtype=torch.float64),
        ).numpy()
        paper = math.exp(-abs(isaac_pitch(q) - 4.71) / 1.0)
        ours = float(pitch_factor(state_pitch(model, q), CFG))
        # exact up to the vertical; past it Isaac's pitch folds about 4.71, not 3 pi / 2 (0.0024 rad apart)
        tolerance = 1e-5 if alpha >= -math.pi / 2 else 0.005
        assert ours == pytest.approx(paper, abs=tolerance), (alpha, yaw)


def state_pitch(model, q_wxyz) -> torch.Tensor:
    """The env's pitch for a base orientation, via a real MuJoCo state."""

    class OneSim:
        qpos = torch.tensor([[0, 0, 1.0, *q_wxyz, *([0.0] * 8)]], dtype=torch.float64)
        qvel = torch.zeros(1, 14, dtype=torch.float64)
        foot_pos = torch.zeros(1, 4, 3)
        foot_force = torch.zeros(1, 4)
        link_contacts = torch.zeros(1, 9)
        foot_radius = 0.016

        @staticmethod
        def ground_height(xy):
            return torch.zeros(xy.shape[:-1])

    return RobotState.from_backend(OneSim, 1.0).pitch


def test_state_quantities_match_mujoco_on_a_constructed_state(solo8):
    """Heights, heading velocity and contacts read from a state set in the simulator, checked
    against an independent MjData; then the rewards equal the formulas on those numbers."""
    env = SkillEnv(EnvConfig(num_envs=2, seed=0))
    yaw = 0.5
    qpos = torch.zeros(2, 15, dtype=torch.float64)
    qpos[:, 2] = 0.30
    qpos[:, 3], qpos[:, 6] = math.cos(yaw / 2), math.sin(yaw / 2)
    qpos[:, 7:] = torch.tensor([0.3, -1.2, 0.9, -1.8, 0.6, -1.0, 0.8, -1.6])
    qvel = torch.zeros(2, 14, dtype=torch.float64)
    qvel[:, :3] = torch.tensor([0.3, 0.1, 0.0])
    ids = torch.arange(2)
    env.backend.set_state(ids, qpos, qvel)
    env.backend.forward(ids)
    state = env.robot_state()

    data = mujoco.MjData(env.backend.model)
    data.qpos[:], data.qvel[:] = qpos[0].numpy(), qvel[0].numpy()
    mujoco.mj_forward(env.backend.model, data)
    feet_z = np.array([data.site(f).xpos[2] for f in solo8.foot_frames])
    np.testing.assert_allclose(state.foot_height[0].numpy(), feet_z - solo8.foot_radius, atol=1e-6)
    assert float(state.base_height[0]) == pytest.approx(0.30, abs=1e-6)
    v = 0.3 * math.cos(yaw) + 0.1 * math.sin(yaw)  # velocity along the heading (yaw)
    assert float(state.forward_velocity[0]) == pytest.approx(v, abs=1e-6)
    assert not state.foot_contact.any()  # 30 cm up: no foot touches
    terms = env.goal_rewards.compute(state, torch.tensor([QUADRUPED, BIPED]), torch.tensor([0.25, 0.25]))
    lift = np.mean(np.exp(-np.abs(feet_z - solo8.foot_radius - 0.03) / 0.025))
    assert float(terms["quad_foot_lift"][0]) == pytest.approx(lift, rel=1e-5)
    assert float(terms["quad_velocity"][0]) == pytest.approx(math.exp(-abs(0.25 - v) / 0.25), rel=1e-5)
    assert float(terms["biped_velocity"][1]) == pytest.approx(math.exp(-abs(-0.25 - v) / 0.25), rel=1e-5)
    assert float(terms["biped_base_height"][1]) == pytest.approx(math.exp(-0.15 / 0.1), rel=1e-5)


def test_front_feet_down_ends_a_biped_half_only_after_standing():
    from smsl_train.env.config import TerminationConfig
    from smsl_train.env.terminations import TerminationRule

    groups = {"base": [0], "upper_legs": [1, 2, 3, 4], "lower_legs": [5, 6, 7, 8]}
    rule = TerminationRule(TerminationConfig(biped_front_feet_end_after_standing=True), groups, 2,
                           torch.device("cpu"), num_envs=2, biped=BIPED, policy_dt=0.02)
    skill = torch.tensor([BIPED, QUADRUPED])
    failed = torch.zeros(2, dtype=torch.bool)
    length = torch.zeros(2, dtype=torch.long)

    def step(front_height, front_contact):
        state = constructed_state(
            2, foot_height=torch.tensor([[front_height, front_height, 0.0, 0.0]] * 2),
            foot_contact=torch.tensor([[front_contact, front_contact, True, True]] * 2))
        return rule.evaluate(state, skill, failed, length, 1000, None).terminated.tolist()

    assert step(0.0, True) == [False, False]  # on four feet before rising: free
    assert step(0.20, False) == [False, False]  # rising, not yet above 0.25 m
    assert step(0.30, False) == [False, False]  # stood
    assert step(0.0, True) == [True, False]  # tipped onto the front feet: the biped ends, the quadruped never
    rule.reset(torch.tensor([0]))  # a new half starts free again
    assert step(0.0, True) == [False, False]
    off = TerminationRule(TerminationConfig(), groups, 2, torch.device("cpu"), num_envs=2, biped=BIPED, policy_dt=0.02)
    rule = off
    assert step(0.30, False) == [False, False] and step(0.0, True) == [False, False]  # the paper's rule


def test_contact_grace_lets_only_the_base_end_the_first_steps_of_a_half():
    from smsl_train.env.config import TerminationConfig
    from smsl_train.env.terminations import TerminationRule

    groups = {"base": [0], "upper_legs": [1, 2, 3, 4], "lower_legs": [5, 6, 7, 8]}
    # 0.1 s of grace for the quadruped at 0.02 s per step = 5 steps; none for the biped.
    rule = TerminationRule(TerminationConfig(contact_grace_s=(0.0, 0.1)), groups, 2, torch.device("cpu"),
                           num_envs=2, biped=BIPED, policy_dt=0.02)
    skill = torch.tensor([BIPED, QUADRUPED])
    failed = torch.zeros(2, dtype=torch.bool)
    length = torch.zeros(2, dtype=torch.long)
    rule.reset(torch.tensor([0, 1]))

    def step(link):
        contacts = torch.zeros(2, 9, dtype=torch.bool)
        contacts[:, link] = True
        ends = rule.evaluate(constructed_state(2, link_contacts=contacts), skill, failed, length, 1000, None)
        forgiven.append(ends.graced_contact.tolist())
        return ends.contact.tolist()

    forgiven = []
    for _ in range(5):  # a shin (link 6) on the ground: the biped ends at once, the quadruped is in grace
        assert step(6) == [True, False]
    assert forgiven == [[False, True]] * 5  # the contact the grace forgave (the env's optional penalty)
    assert step(6) == [True, True]  # the 6th step of the half: the grace is over
    rule.reset(torch.tensor([1]))  # a skill switch restarts the grace
    assert step(2) == [True, False]  # an upper leg is in grace too
    assert step(0) == [True, True]  # the base always ends the half
    assert forgiven[5:] == [[False, False], [False, True], [False, False]]  # a terminal contact is not forgiven
    with pytest.raises(InputError, match="one entry per skill"):
        TerminationRule(TerminationConfig(contact_grace_s=(1.0,)), groups, 2, torch.device("cpu"),
                        num_envs=2, biped=BIPED, policy_dt=0.02)


def test_scale_to_optimum_pays_each_skill_its_share_of_the_optimum():
    import dataclasses

    from smsl_train.env.rewards import optimal_goal_rewards

    heights = torch.tensor([[0.03, 0.0, 0.055, 0.03]])
    state = constructed_state(foot_height=heights, forward_velocity=torch.tensor([0.2]))
    scaled_cfg = dataclasses.replace(CFG, scale_to_optimum=True)
    optimum = optimal_goal_rewards(CFG, DT)
    assert float(optimum[BIPED]) / float(optimum[QUADRUPED]) > 5  # the scales the option evens out
    for skill in (QUADRUPED, BIPED):
        plain = compute(state, skill, 0.3)
        scaled = compute(state, skill, 0.3, GoalRewards(1, scaled_cfg, DT, torch.device("cpu")))
        assert float(plain["goal_paid"]) == float(plain["goal"])  # off: paid as defined
        assert float(scaled["goal"]) == pytest.approx(float(plain["goal"]), rel=1e-6)  # ACSM sees r^G
        assert float(scaled["goal_paid"]) == pytest.approx(float(plain["goal"]) / float(optimum[skill]), rel=1e-6)
