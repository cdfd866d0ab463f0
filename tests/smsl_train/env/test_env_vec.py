"""The VecEnv end to end: determinism, expert resets, terminal transitions, observations, commands."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
import torch
from env_helpers import biped_motion, trot_motion

from dataset_tools.files import InputError
from smsl_train.env import BIPED, QUADRUPED, EnvConfig, ExpertMotion, ExpertResetSource, FixedSkillSampler, SkillEnv
from smsl_train.env.commands import is_switch
from smsl_train.env.config import CommandConfig, DomainRandomization, ObservationNoise, ResetConfig
from smsl_train.env.observations import CRITIC_EXTRA_LAYOUT, POLICY_LAYOUT, layout_slices, policy_layout
from smsl_train.env.resets import SOURCE_EXPERT, ResetStates


def short(num_envs=16, episode=30, switch=15, **kw):
    return EnvConfig(
        num_envs=num_envs,
        seed=kw.pop("seed", 3),
        commands=CommandConfig(episode_steps=episode, switch_step=switch),
        **kw,
    )


def rollout(env, steps, seed=11):
    gen = torch.Generator().manual_seed(seed)
    out = []
    with torch.inference_mode():
        for _ in range(steps):
            actions = 1.5 * torch.randn(env.num_envs, env.num_actions, generator=gen)
            obs, rew, done, extras = env.step(actions)
            out.append((obs["critic"].clone(), rew.clone(), done.clone(), extras["next_obs"]["amp"].clone()))
    return out


def test_same_seed_same_trajectory_and_another_seed_differs(solo8):
    motions = [trot_motion(solo8.default_pose), biped_motion()]
    cfg = short(resets=ResetConfig(p_random=0.5))
    a = rollout(SkillEnv(cfg, expert=motions), 40)
    b = rollout(SkillEnv(cfg, expert=motions), 40)
    assert sum(int(d.sum()) for _, _, d, _ in a) > 16  # time-outs and falls: resets were exercised
    for (oa, ra, da, na), (ob, rb, db, nb) in zip(a, b, strict=True):
        assert torch.equal(oa, ob) and torch.equal(ra, rb) and torch.equal(da, db) and torch.equal(na, nb)
    c = rollout(SkillEnv(short(seed=4, resets=ResetConfig(p_random=0.5)), expert=motions), 5)
    assert not torch.equal(a[0][0], c[0][0])


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_expert_reset_puts_the_lowest_foot_on_the_ground(solo8, terrain):
    motions = [trot_motion(solo8.default_pose), biped_motion()]
    env = SkillEnv(short(num_envs=64, terrain=terrain), expert=motions)
    state = env.robot_state()
    assert (env.reset_source == SOURCE_EXPERT).all()
    lowest = state.foot_height.min(-1).values
    assert lowest.abs().max() < 1e-5, lowest  # sphere bottom on the ground under it
    # biped-commanded environments start from the nose-up biped clip, quadrupeds level
    biped = env.commands.skill == BIPED
    assert biped.any() and (~biped).any()
    assert (state.pitch[biped] > 1.2).all() and (state.pitch[~biped].abs() < 0.1).all()


def test_expert_velocities_are_finite_differences(solo8):
    trot = trot_motion(solo8.default_pose, freq=1.0, amplitude=0.2)
    src = ExpertResetSource([trot, biped_motion(pitch_rate=0.5)], solo8)
    t = np.arange(len(trot.q)) / trot.fps
    phase = np.array([0, 0, np.pi, np.pi, np.pi, np.pi, 0, 0])
    analytic = 0.2 * 2 * np.pi * np.cos(2 * np.pi * t[:, None] + phase)
    inner = slice(1, len(t) - 1)  # central differences inside the clip
    np.testing.assert_allclose(src.joint_vel[: len(t)][inner].numpy(), analytic[inner], atol=0.01)
    biped_w = src.base_ang_vel[len(t) :].numpy()  # constant pitch rate about y: (0, -0.5, 0) in the body
    np.testing.assert_allclose(biped_w, np.tile([0.0, -0.5, 0.0], (len(biped_w), 1)), atol=1e-4)


def test_bad_clips_are_rejected_with_the_clip_named(solo8):
    trot = trot_motion(solo8.default_pose)
    bad = trot.__class__(q=trot.q[:, :7], base_quat_xyzw=trot.base_quat_xyzw, fps=50, skill="quadruped", name="c1")
    with pytest.raises(ValueError, match="clip c1: q has shape"):
        ExpertResetSource([bad], solo8)
    nan = trot.q.copy()
    nan[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ExpertResetSource([trot.__class__(q=nan, base_quat_xyzw=trot.base_quat_xyzw, fps=50, skill=1)], solo8)
    with pytest.raises(ValueError, match="unknown skill 'hop'"):
        ExpertResetSource([trot.__class__(q=trot.q, base_quat_xyzw=trot.base_quat_xyzw, fps=50, skill="hop")], solo8)


def test_terminal_transition_carries_the_pre_reset_state():
    env = SkillEnv(short(num_envs=4))
    ids = torch.tensor([0])
    qpos = env.backend.qpos[:1].clone()
    qpos[0, 2] = 0.06  # base 6 cm up with the legs in the default pose: legs dug into the floor
    env.backend.set_state(ids, qpos, torch.zeros(1, 14, dtype=torch.float64))
    env.backend.forward(ids)
    # the physics of that step, replayed on an independent MjData
    model = env.backend.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0].numpy()
    data.ctrl[:] = env.default_pose.numpy()
    mujoco.mj_forward(model, data)
    for _ in range(4):
        mujoco.mj_step(model, data)
    obs, _, dones, extras = env.step(torch.zeros(4, 8))
    assert bool(dones[0]) and not bool(extras["time_outs"][0])
    assert not dones[1:].any()
    nxt = extras["next_obs"]
    np.testing.assert_allclose(nxt["amp"][0].numpy(), data.qpos[7:], atol=1e-4)  # s' before the reset
    assert float(nxt["policy"][0, 4]) < 0.1  # base height column: still down in the floor
    assert float(obs["policy"][0, 4]) > 0.15  # the returned observation is the new episode's start
    assert int(env.episode_length_buf[0]) == 0
    for key in ("policy", "critic", "amp"):  # rows that did not reset are the same observation
        assert torch.equal(nxt[key][1:], obs[key][1:])
    full = env._observe()  # all rows' observation of the current state, as computed for step 0
    for key in ("policy", "critic", "amp"):  # the reset row's is that of its new state
        torch.testing.assert_close(obs[key][0], full[key][0])
    assert float(extras["log"]["/termination/contact"]) == pytest.approx(0.25)


def test_time_outs_are_flagged_and_bootstrappable():
    env = SkillEnv(short(num_envs=4, episode=5, switch=3))
    for k in range(5):
        _, _, dones, extras = env.step(torch.zeros(4, 8))
        if k < 4:
            assert not dones.any()
    assert dones.all() and extras["time_outs"].all()
    assert (env.episode_length_buf == 0).all()


def test_gait_clock_runs_with_the_episode_and_restarts_at_reset():
    hz = 1.67
    env = SkillEnv(dataclasses.replace(short(num_envs=4, episode=6, switch=3), gait_clock_hz=hz))
    cols = layout_slices(policy_layout(False, True))["gait_clock"]
    obs = env.get_observations()
    assert obs["policy"].shape == (4, 34) and obs["critic"].shape == (4, 48)
    for k in range(1, 9):  # the episodes time out after 6 steps: the clock starts again at 0
        if k > 1:
            obs, *_ = env.step(torch.zeros(4, 8))
        t = ((k - 1) % 6) * 0.02
        expected = torch.tensor([math.sin(2 * math.pi * hz * t), math.cos(2 * math.pi * hz * t)])
        torch.testing.assert_close(obs["policy"][:, cols], expected.expand(4, 2), atol=1e-6, rtol=0)
        torch.testing.assert_close(obs["critic"][:, cols], obs["policy"][:, cols])
    noisy = SkillEnv(dataclasses.replace(short(num_envs=4), gait_clock_hz=hz, noise=ObservationNoise(joint_pos=0.3)))
    assert (noisy.get_observations()["policy"][:, cols] == torch.tensor([0.0, 1.0])).all()  # never noised


def test_skill_command_switches_at_the_switch_step():
    env = SkillEnv(short(num_envs=3, episode=10, switch=4), skill_sampler=FixedSkillSampler(QUADRUPED, BIPED))
    skill_cols = layout_slices(POLICY_LAYOUT)["command"]
    assert (env.get_observations()["policy"][:, skill_cols][:, 1:] == torch.tensor([0.0, 1.0])).all()
    for k in range(1, 6):
        obs, _, _, extras = env.step(torch.zeros(3, 8))
        expected_skill = QUADRUPED if k < 4 else BIPED
        assert (env.commands.skill == expected_skill).all(), k
        one_hot = torch.nn.functional.one_hot(torch.tensor(expected_skill), 2).float()
        assert (obs["policy"][:, skill_cols][:, 1:] == one_hot).all()
        assert (extras["skill"] == (QUADRUPED if k <= 4 else BIPED)).all()  # the skill the step was scored under


def test_observation_layout_and_scales(solo8):
    env = SkillEnv(short(num_envs=8), expert=[trot_motion(solo8.default_pose)])
    obs = env.get_observations()
    assert obs["policy"].shape == (8, 32) and obs["critic"].shape == (8, 46) and obs["amp"].shape == (8, 8)
    assert obs["policy"].dtype == torch.float32
    qpos, qvel = env.backend.qpos.numpy(), env.backend.qvel.numpy()
    p = layout_slices(POLICY_LAYOUT)
    pol = obs["policy"].numpy()
    quat_xyzw = qpos[:, [4, 5, 6, 3]] * np.sign(qpos[:, 3:4])
    np.testing.assert_allclose(pol[:, p["base_quat"]], quat_xyzw, atol=1e-6)
    np.testing.assert_allclose(pol[:, p["base_height"]][:, 0], qpos[:, 2], atol=1e-6)  # flat floor at 0
    np.testing.assert_allclose(pol[:, p["joint_pos"]], qpos[:, 7:] - solo8.default_pose, atol=1e-6)
    np.testing.assert_allclose(pol[:, p["joint_vel"]], 0.05 * qvel[:, 6:], atol=1e-5)
    assert np.abs(qvel[:, 6:]).max() > 0.1  # the clip's finite-difference velocities are in the state
    assert (pol[:, p["last_action"]] == 0).all()
    cmd = pol[:, p["command"]]
    np.testing.assert_allclose(cmd[:, 0], env.commands.velocity.numpy())
    assert (np.abs(cmd[:, 0]) <= 0.5).all()
    np.testing.assert_array_equal(cmd[:, 1:].argmax(1), env.commands.skill.numpy())
    crit = obs["critic"].numpy()
    np.testing.assert_allclose(crit[:, :32], pol, atol=0)
    c = layout_slices(CRITIC_EXTRA_LAYOUT)
    extra = crit[:, 32:]
    for k in range(8):
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, qpos[k, 3:7])
        np.testing.assert_allclose(extra[k, c["base_lin_vel"]], rot.reshape(3, 3).T @ qvel[k, :3], atol=1e-5)
    np.testing.assert_allclose(extra[:, c["base_ang_vel"]], 0.25 * qvel[:, 3:6], atol=1e-5)
    np.testing.assert_allclose(obs["amp"].numpy(), qpos[:, 7:], atol=1e-6)
    actions = torch.full((8, 8), 0.3)
    obs, *_ = env.step(actions)
    np.testing.assert_allclose(obs["policy"][:, p["last_action"]].numpy(), 0.3, atol=1e-7)

    # the optional gyro input: the same 32 columns, then the base angular velocity
    gyro = SkillEnv(dataclasses.replace(short(num_envs=8), policy_base_ang_vel=True),
                    expert=[trot_motion(solo8.default_pose)])
    g = gyro.get_observations()
    assert g["policy"].shape == (8, 35) and g["critic"].shape == (8, 49)
    wide = layout_slices(policy_layout(True))
    assert list(wide)[:-1] == list(p) and wide["base_ang_vel"] == slice(32, 35)
    np.testing.assert_allclose(g["policy"][:, wide["base_ang_vel"]].numpy(), 0.25 * gyro.backend.qvel.numpy()[:, 3:6],
                               atol=1e-5)
    np.testing.assert_allclose(g["policy"][:, :32].numpy(), pol, atol=1e-6)  # same seed, same start


def test_shin_contact_terminates_both_skills_but_feet_do_not():
    env = SkillEnv(short(num_envs=2))
    state = env.robot_state()
    rule, groups = env.terminations, env.backend.link_contact_groups
    skills = torch.tensor([BIPED, QUADRUPED])
    for group in ("base", "upper_legs", "lower_legs"):
        state.link_contacts = torch.zeros(2, 9, dtype=torch.bool)
        state.link_contacts[:, groups[group][-1]] = True  # e.g. the HR shin: kneeling
        ends = rule.evaluate(state, skills, torch.zeros(2, dtype=torch.bool), torch.zeros(2), 1000, None)
        assert ends.terminated.all(), group
    state.link_contacts = torch.zeros(2, 9, dtype=torch.bool)
    state.foot_contact[:] = True
    ends = rule.evaluate(state, skills, torch.zeros(2, dtype=torch.bool), torch.zeros(2), 1000, None)
    assert not ends.terminated.any()
    state.roll = torch.tensor([1.2, 0.0])
    state.pitch = torch.tensor([0.0, 2.5])
    ends = rule.evaluate(state, skills, torch.zeros(2, dtype=torch.bool), torch.zeros(2), 1000, None)
    assert ends.orientation.all()


def test_kneeling_on_the_hind_shins_is_detected_by_the_contact_sensors():
    """A nose-up body resting on its hind knees: the shin sensors fire and the episode ends."""
    env = SkillEnv(short(num_envs=1))
    q = torch.tensor([0.0, 0.0, 0.0, 0.0, 1.6, -2.6, 1.6, -2.6], dtype=torch.float64)  # hind shins folded
    qpos = torch.zeros(1, 15, dtype=torch.float64)
    angle = -math.radians(70)
    qpos[0, 3:7] = torch.tensor([math.cos(angle / 2), 0, math.sin(angle / 2), 0])
    qpos[0, 7:] = q
    from smsl_train.env.resets import place_on_ground

    place_on_ground(env.backend, torch.tensor([0]), qpos, torch.zeros(1, 14, dtype=torch.float64), -0.004)
    state = env.robot_state()
    touching = {env.backend.link_contact_names[k] for k in torch.nonzero(state.link_contacts[0]).flatten().tolist()}
    assert touching & {"HL_LOWER_LEG", "HR_LOWER_LEG", "HL_UPPER_LEG", "HR_UPPER_LEG"}, touching


def test_state_sampler_hook_and_random_share(solo8):
    class Sampler:
        calls = 0

        def sample(self, n, skills, generator):
            Sampler.calls += 1
            q = torch.tensor(solo8.default_pose, dtype=torch.float32).repeat(n, 1)
            q[:, 1] = -2.0  # recognisable
            quat = torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1)
            return ResetStates(q, quat, torch.zeros(n, 8), torch.zeros(n, 3), torch.zeros(n, 3))

    env = SkillEnv(
        short(num_envs=200, resets=ResetConfig(p_state_sampler=0.3)),
        expert=[trot_motion(solo8.default_pose)],
        state_sampler=Sampler(),
    )
    from_sampler = (env.backend.qpos[:, 8] == -2.0).float().mean()
    assert Sampler.calls == 1 and 0.2 < float(from_sampler) < 0.4


def test_domain_randomization_and_noise_change_what_they_should():
    dr = DomainRandomization(
        friction_range=(0.4, 0.6),
        added_base_mass_range=(0.3, 0.3),
        kp_scale_range=(0.5, 0.5),
        kd_scale_range=(2.0, 2.0),
        push_interval=0.04,
    )
    env = SkillEnv(short(num_envs=4, randomization=dr, noise=ObservationNoise(joint_pos=0.3, joint_vel=0.5)))
    b = env.backend.batch
    friction = b.expanded("geom_friction")[:, env.backend.ground_geom, 0]
    assert ((friction >= 0.4) & (friction <= 0.6)).all()
    assert np.allclose(b.expanded("body_mass")[:, env.backend.base_body], env.backend._nominal_base_mass + 0.3)
    assert np.allclose(b.expanded("actuator_gainprm")[:, :, 0], 2.5)  # kp 5 x 0.5
    assert np.allclose(b.expanded("actuator_biasprm")[:, :, 2], -0.2)  # -kd 0.1 x 2
    obs = env.get_observations()
    p = layout_slices(POLICY_LAYOUT)
    noise = obs["policy"][:, p["joint_pos"]] - obs["critic"][:, p["joint_pos"]]
    assert 0 < noise.abs().max() <= 0.3 and noise.std() > 0.05
    assert torch.equal(obs["policy"][:, p["command"]], obs["critic"][:, p["command"]])
    env.step(torch.zeros(4, 8))
    before = env.backend.qvel[:, :2].clone()
    env.step(torch.zeros(4, 8))  # step 2 = 0.04 s: a push lands before the physics
    assert (env.backend.qvel[:, :2] - before).abs().max() > 0.05


def test_an_unstable_simulation_ends_its_episode_as_invalid(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to ./MUJOCO_LOG.TXT
    env = SkillEnv(short(num_envs=3))
    env.backend.qvel[0, 6] = float("nan")  # MuJoCo resets such a simulation inside mj_step
    env.backend.qvel[1, 6] = 1e12
    obs, _, dones, extras = env.step(torch.zeros(3, 8))
    assert dones[:2].all() and not dones[2]
    assert float(extras["log"]["/termination/invalid"]) == pytest.approx(2 / 3)
    assert not extras["time_outs"].any()
    assert all(torch.isfinite(obs[k]).all() for k in ("policy", "critic", "amp"))


def test_a_state_taken_from_the_env_restarts_as_itself_on_the_ground(solo8):
    """What an STA buffer stores (ResetStates.from_robot_state) resets to the same pose."""
    env = SkillEnv(short(num_envs=6, resets=ResetConfig(random_yaw=False)), expert=[biped_motion()])
    for _ in range(3):
        env.step(torch.zeros(6, 8))
    before = env.robot_state()
    saved = ResetStates.from_robot_state(before, torch.tensor([1, 4]))

    class Replay:
        def sample(self, n, skills, generator):
            return ResetStates(
                *(
                    t[:n]
                    for t in (saved.joint_pos, saved.base_quat, saved.joint_vel, saved.base_lin_vel, saved.base_ang_vel)
                )
            )

    env2 = SkillEnv(
        short(num_envs=2, resets=ResetConfig(p_state_sampler=1.0, random_yaw=False)), state_sampler=Replay()
    )
    after = env2.robot_state()
    np.testing.assert_allclose(after.joint_pos.numpy(), saved.joint_pos.numpy(), atol=1e-6)
    np.testing.assert_allclose(after.base_quat.numpy(), saved.base_quat.numpy(), atol=1e-6)
    np.testing.assert_allclose(after.joint_vel.numpy(), saved.joint_vel.numpy(), atol=1e-5)
    assert after.foot_height.min(-1).values.abs().max() < 1e-5


def test_expert_motion_from_a_clip_like_object_checks_the_joint_order(solo8):
    trot = trot_motion(solo8.default_pose)

    class Clip:  # the fields of dataset_tools.Clip that the env reads
        robot, fps, q, base_quat_xyzw, skill = "solo8", 50.0, trot.q, trot.base_quat_xyzw, "trot"
        joint_names = solo8.joint_names
        meta = {"name": "trot_01"}

    motion = ExpertMotion.from_clip(Clip(), skill="quadruped")
    assert motion.name == "trot_01" and motion.skill == "quadruped"
    assert ExpertResetSource([motion], solo8).num_frames == len(trot.q)
    Clip.joint_names = tuple(reversed(solo8.joint_names))
    with pytest.raises(InputError, match="clip trot_01: joint order"):
        ExpertResetSource([ExpertMotion.from_clip(Clip(), skill="quadruped")], solo8)


def test_feet_do_not_sink_into_the_floor_while_standing(solo8):
    """Stiff foot contact (robots/solo8.toml): once settled (after 1 s) the feet of a standing robot
    stay within 2 mm of the floor; the landing from a moving clip frame sinks them less than 6 mm."""
    env = SkillEnv(short(num_envs=8, episode=200, switch=100), expert=[trot_motion(solo8.default_pose)])
    heights = []
    with torch.inference_mode():
        for _ in range(100):
            _, _, dones, _ = env.step(torch.zeros(8, 8))
            heights.append(float(env.robot_state().foot_height.min()))
    assert not dones.any()
    assert -0.006 < min(heights[:50]) and -0.002 < min(heights[50:]) < 0.0


class _RecordingSampler:
    """Quadruped at the episode start, then the other skill at every switch; records the steps."""

    def __init__(self, env_steps):
        self.env_steps, self.calls = env_steps, []

    def sample(self, env_ids, previous, generator):
        self.calls.append(int(self.env_steps()))
        if previous is None:
            return torch.full((len(env_ids),), QUADRUPED, dtype=torch.long)
        return 1 - previous


def test_switch_interval_draws_the_command_again_every_interval():
    env = None
    sampler = _RecordingSampler(lambda: env.episode_length_buf[0] if env is not None else -1)
    cfg = EnvConfig(num_envs=2, seed=3, commands=CommandConfig(episode_steps=12, switch_step=3, switch_interval=3))
    env = SkillEnv(cfg, skill_sampler=sampler)
    sampler.calls.clear()
    skills = []
    for _ in range(11):
        env.step(torch.zeros(2, 8))
        skills.append(int(env.commands.skill[0]))
    assert sampler.calls == [3, 6, 9]  # after switch_step, every switch_interval steps; none at the time-out
    assert skills == [QUADRUPED] * 2 + [BIPED] * 3 + [QUADRUPED] * 3 + [BIPED] * 3
    # the paper's single switch, and a negative interval refused as an input error
    assert is_switch(CommandConfig(switch_step=3), torch.arange(12)).nonzero().flatten().tolist() == [3]
    with pytest.raises(InputError, match="switch_interval"):
        CommandConfig(switch_interval=-1)


def _clock_phase_steps(env, steps, actions=None):
    """The policy observation's gait clock after each of ``steps`` zero-action steps, as policy
    steps on the clock (the clock's angle over 2 pi f dt), and the steps' dones."""
    cols = layout_slices(policy_layout(False, True))["gait_clock"]
    hz, out, dones = env.cfg.gait_clock_hz, [], []
    with torch.inference_mode():
        for _ in range(steps):
            obs, _, done, _ = env.step(torch.zeros(env.num_envs, 8))
            sin, cos = obs["policy"][:, cols].unbind(-1)
            angle = torch.atan2(sin, cos) % (2 * math.pi)
            out.append(torch.round(angle / (2 * math.pi * hz * env.dt)).long())
            dones.append(done)
    return torch.stack(out, 1), torch.stack(dones, 1)


def test_the_gait_clock_restarts_where_the_skill_command_changes():
    # 1 / (20 dt): the clock's angle maps back to a unique step count below 20
    hz = 1.0 / (20 * 0.02)
    commands = CommandConfig(episode_steps=13, switch_step=3, switch_interval=4)  # switches after steps 3, 7, 11
    cfg = dataclasses.replace(short(num_envs=3), commands=commands, gait_clock_hz=hz, gait_clock_restarts_at_switch=True)

    class Alternate:  # quadruped, biped, biped, quadruped: the second switch keeps the skill
        def __init__(self):
            self.n = 0

        def sample(self, ids, previous, generator):
            skill = [QUADRUPED, BIPED, BIPED, QUADRUPED][self.n % 4]
            self.n += 1
            return torch.full((len(ids),), skill, dtype=torch.long)

    env = SkillEnv(cfg, skill_sampler=Alternate())
    clock, dones = _clock_phase_steps(env, 15)
    assert not dones[:, :12].any() and dones[:, 12].all()  # the episodes end at their time-out
    # from the episode start; from the switch to biped after step 3; on through the switch after
    # step 7 (biped again: no restart); from the switch to quadruped after step 11; from the next
    # episode's start after the time-out at step 13
    expected = torch.tensor([1, 2, 0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 0, 1, 2])
    assert (clock == expected).all(), clock
    plain = SkillEnv(dataclasses.replace(cfg, gait_clock_restarts_at_switch=False), skill_sampler=Alternate())
    assert (_clock_phase_steps(plain, 15)[0] == torch.tensor([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0, 1, 2])).all()
    # a command set from outside (play, tracking) restarts the clock where it changes the skill
    env = SkillEnv(dataclasses.replace(cfg, commands=CommandConfig(episode_steps=50, switch_step=40)),
                   skill_sampler=FixedSkillSampler(QUADRUPED))
    with torch.inference_mode():
        _clock_phase_steps(env, 2)
        env.set_commands(torch.tensor([QUADRUPED, QUADRUPED, BIPED]), 0.0)  # the third row restarts
        _clock_phase_steps(env, 1)
        env.set_commands(torch.tensor([BIPED, QUADRUPED, BIPED]), 0.0)  # the first row restarts
    assert (_clock_phase_steps(env, 1)[0][:, 0] == torch.tensor([1, 4, 2])).all()
    with pytest.raises(InputError, match="needs the gait clock"):
        EnvConfig(gait_clock_restarts_at_switch=True)
