"""The shipped expert dataset (motions/): rebuilt byte for byte, valid, gaits as the paper's,
physically plausible under the robot's PD controller, consumable by the training env."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from dataset_tools import load_clip
from dataset_tools.clips.validate import validate_file
from dataset_tools.keyframes import build_clips
from dataset_tools.render.playback import foot_heights, playback_qpos

MOTIONS = REPO / "motions"
SOURCES = sorted((MOTIONS / "sources").glob("*.toml"))
NAMES = ("biped_walk", "trot_backward", "trot_forward")
CASSI_SOURCES = sorted((MOTIONS / "sources" / "cassi").glob("*.toml"))
CASSI_NAMES = ("crawl", "leap", "stilt", "trot", "walk", "wave")
CONTACT = 1e-3  # m: a foot bottom this close to the floor touches it (the clips put stance feet at 0)


@pytest.fixture(scope="module")
def clips():
    return {name: load_clip(MOTIONS / f"{name}.mcap") for name in NAMES}


def _contacts(clip, robot):
    qpos = playback_qpos(clip, robot)
    return foot_heights(robot, qpos) < CONTACT, foot_heights(robot, qpos)


def test_sources_and_clips_are_the_three_skills():
    assert [p.stem for p in SOURCES] == list(NAMES)
    assert sorted(p.stem for p in MOTIONS.glob("*.mcap")) == list(NAMES)
    assert sorted(p.stem for p in (MOTIONS / "plots").glob("*.png")) == list(NAMES)


@pytest.mark.parametrize(("folder", "sources", "names"), [
    (MOTIONS, SOURCES, NAMES),
    (MOTIONS / "cassi", CASSI_SOURCES, CASSI_NAMES),  # the Cassi baseline's six gaits (docs/cassi.md)
])
def test_make_motions_rebuilds_the_committed_clips_byte_for_byte(folder, sources, names, tmp_path):
    written = build_clips(sources, tmp_path / "motions", tmp_path / "plots", progress=False)
    assert [p.name for p in written] == [f"{n}.mcap" for n in names]
    assert sorted(p.stem for p in folder.glob("*.mcap")) == list(names)
    for path in written:
        assert path.read_bytes() == (folder / path.name).read_bytes(), f"{path.name} differs from {folder}"
        assert (tmp_path / "plots" / f"{path.stem}.png").stat().st_size > 10_000


@pytest.mark.parametrize("name", NAMES)
def test_each_clip_validates_clean_with_provenance(name, clips):
    report = validate_file(MOTIONS / f"{name}.mcap")
    assert report.status == "clean", [f.message for f in report.findings]
    clip = clips[name]
    assert clip.fps == 50.0 and 4.0 <= clip.duration_s <= 10.0
    meta = clip.meta
    assert meta["converter"] == "smsl-dataset keyframes" and meta["licence"] == "CC-BY-4.0"
    assert meta["source"]["format"] == "smsl-keyframes" and meta["source"]["file"] == f"{name}.toml"
    import hashlib

    assert meta["source"]["sha256"] == hashlib.sha256((MOTIONS / "sources" / f"{name}.toml").read_bytes()).hexdigest()
    q = meta["quality"]
    assert q["max_skate_m"] < 1e-4 and q["max_stance_height_error_m"] < 1e-6 and q["min_limit_margin_rad"] > 0


@pytest.mark.parametrize(("name", "direction"), [("trot_forward", +1), ("trot_backward", -1)])
def test_trot_alternates_diagonal_pairs(name, direction, clips, solo8):
    clip = clips[name]
    contact, heights = _contacts(clip, solo8)
    fl_hr = np.array([True, False, False, True])
    fr_hl = ~fl_hr
    n_down = contact.sum(axis=1)
    assert n_down.min() >= 2  # never fewer than two feet on the floor
    pair = contact[n_down == 2]
    assert np.all((pair == fl_hr).all(axis=1) | (pair == fr_hl).all(axis=1))  # only diagonal pairs
    assert (n_down == 2).mean() > 0.85  # four feet down only at the switches
    # The pattern sequence (four-feet frames dropped) alternates, each phase ~0.3 s.
    seq = [int(row[0]) for row in contact[n_down == 2]]
    switches = np.flatnonzero(np.diff(seq)) + 1
    runs = np.diff(np.concatenate([[0], switches, [len(seq)]]))
    assert len(runs) >= 2 * 10
    assert np.all(runs[1:-1] >= 12) and np.all(runs[1:-1] <= 16)  # frames at 50 Hz, 0.3 s phase less the switch frame
    assert heights.max() > 0.04  # the swing feet lift
    # Stance feet move against the walking direction relative to the body (base above the origin).
    model = solo8.mujoco_model(visual=False)
    import mujoco

    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in solo8.foot_frames]
    feet_x = []
    for qp in playback_qpos(clip, solo8, model):
        data.qpos[:] = qp
        mujoco.mj_kinematics(model, data)
        feet_x.append(data.site_xpos[sites, 0].copy())
    vx = np.diff(np.array(feet_x), axis=0) * clip.fps
    planted = contact[1:] & contact[:-1]
    assert np.sign(np.median(-vx[planted])) == direction
    assert -vx[planted].mean() == pytest.approx(clip.meta["quality"]["base_speed_mps"], rel=0.05)


def test_biped_front_feet_never_touch_and_hind_feet_alternate(clips, solo8):
    clip = clips["biped_walk"]
    contact, heights = _contacts(clip, solo8)
    assert not contact[:, :2].any()
    assert heights[:, :2].min() > 0.25  # eq. 13's highest step, both front feet, every frame
    hind = contact[:, 2:]
    assert hind.any(axis=1).all()  # always standing on at least one hind foot
    single = hind[hind.sum(axis=1) == 1]
    assert (hind.sum(axis=1) == 1).mean() >= 0.75  # double support only around the touchdowns
    seq = single[:, 0].astype(int)  # 1 = HL alone, 0 = HR alone
    switches = np.flatnonzero(np.diff(seq))
    assert len(switches) >= 2 * 10  # alternating every half cycle
    qpos = playback_qpos(clip, solo8)
    assert qpos[:, 2].mean() == pytest.approx(0.45, abs=0.02)  # eq. 17's base height


def test_biped_stance_feet_are_under_the_centre_of_mass(clips, solo8):
    """Static balance in double support, measured in MuJoCo (an engine independent of the keyframe
    pipeline's Pinocchio check): the whole-body CoM over the line between the two hind feet."""
    import mujoco

    clip = clips["biped_walk"]
    model = solo8.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in solo8.foot_frames]
    # Stance feet are on the floor to 1 um (the keyframe check); a foot that has just lifted is
    # 0.6 mm up, so the gait's 1 mm contact threshold would count it as support.
    contact = foot_heights(solo8, playback_qpos(clip, solo8, model), model) < 1e-5
    double, single_ahead = [], []
    for t, qpos in enumerate(playback_qpos(clip, solo8, model)):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com = data.subtree_com[model.body(solo8.base_link).id, :2]
        hl, hr = data.site_xpos[sites[2], :2], data.site_xpos[sites[3], :2]
        if contact[t, 2] and contact[t, 3]:
            line = hr - hl
            double.append(abs(line[0] * (com[1] - hl[1]) - line[1] * (com[0] - hl[0])) / np.linalg.norm(line))
        elif contact[t, 2] or contact[t, 3]:
            foot = hl if contact[t, 2] else hr
            single_ahead.append(abs(foot[0] - com[0]))
    assert len(double) >= 2 * 12  # two double-support frames per step
    assert max(double) < 0.005  # the keyframe check's default balance margin
    assert max(single_ahead) < 0.035  # single support: the stance foot passes under the CoM
    balance = clip.meta["quality"]["balance"]
    assert balance["max_double_support_m"] == pytest.approx(max(double), abs=1e-5)
    assert len(balance["com_support_distance_m"]) == clip.num_frames
    for name in ("trot_forward", "trot_backward"):  # dynamic trots, within their files' 4 cm margin
        assert clips[name].meta["quality"]["balance"]["max_double_support_m"] < 0.04


def test_biped_pitch_stays_within_10_degrees_of_vertical(clips):
    quat = clips["biped_walk"].base_quat_xyzw
    x, y, z, w = quat.T
    nose_z = 2 * (x * z - w * y)  # world z of the base's x axis (the nose)
    tilt = np.degrees(np.arccos(np.clip(nose_z, -1, 1)))  # angle of the nose from straight up
    assert tilt.max() < 10.0
    for name in ("trot_forward", "trot_backward"):
        qx, qy, qz, qw = clips[name].base_quat_xyzw.T
        up_z = 1 - 2 * (qx * qx + qy * qy)
        assert up_z.min() > np.cos(np.radians(5))  # level body


@pytest.mark.parametrize("name", NAMES)
def test_pd_tracking_with_held_base_is_within_0_1_rad_rms(name, clips, solo8):
    from dataset_tools.clips.plausibility import track_held_base

    res = track_held_base(clips[name], solo8)
    assert res.rms_rad < 0.1, res.rms_per_joint_rad
    assert res.max_stance_gap_m < 0.005  # the stance feet reach the floor
    assert res.max_penetration_m < 0.002  # and do not sink into it
    assert res.min_leg_clearance_m > 0.01  # no leg passes through another leg or the body


def test_clips_load_into_the_training_env_expert_motion(clips, solo8):
    from smsl_train.env import ExpertMotion
    from smsl_train.env.resets import ExpertResetSource

    motions = [ExpertMotion.from_clip(c) for c in clips.values()]
    assert sorted(m.skill for m in motions) == ["biped", "quadruped", "quadruped"]
    assert [m.name for m in motions] == list(NAMES)
    ExpertResetSource(motions, solo8)  # checks joint order, shapes, finiteness
