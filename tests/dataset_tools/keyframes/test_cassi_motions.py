"""The Cassi baseline's six-gait dataset (motions/cassi/): valid clips whose gaits differ in their
contact pattern and base motion as the SMSL paper's section 5.1 names them."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from conftest import REPO

from dataset_tools import load_clip
from dataset_tools.clips.validate import validate_file
from dataset_tools.render.playback import foot_heights, playback_qpos

FOLDER = REPO / "motions" / "cassi"
GAITS = ("trot", "crawl", "walk", "leap", "stilt", "wave")  # the paper's Tables 3-4
CONTACT = 1e-3  # m, as tests/dataset_tools/keyframes/test_motions.py


@pytest.fixture(scope="module")
def played(solo8):
    out = {}
    for name in GAITS:
        clip = load_clip(FOLDER / f"{name}.mcap")
        qpos = playback_qpos(clip, solo8)
        out[name] = (clip, qpos, foot_heights(solo8, qpos) < CONTACT)
    return out


@pytest.mark.parametrize("name", GAITS)
def test_each_gait_validates_clean_with_provenance(name):
    report = validate_file(FOLDER / f"{name}.mcap")
    assert report.status == "clean", [f.message for f in report.findings]
    clip = load_clip(FOLDER / f"{name}.mcap")
    assert clip.fps == 50.0 and 4.0 <= clip.duration_s <= 6.0 and clip.skill == name
    src = REPO / "motions" / "sources" / "cassi" / f"{name}.toml"
    assert clip.meta["source"]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    q = clip.meta["quality"]
    assert q["max_skate_m"] < 1e-4 and q["max_stance_height_error_m"] < 1e-6 and q["min_limit_margin_rad"] > 0
    assert q["base_speed_mps"] > 0.05  # every gait walks forward


def test_contact_patterns_differ_as_named(played):
    down = {n: c.sum(axis=1) for n, (_, _, c) in played.items()}
    # crawl and wave: one foot at a time, never fewer than three on the floor
    for name in ("crawl", "wave"):
        assert down[name].min() >= 3 and (down[name] == 3).mean() > 0.5
    # crawl has four-foot phases between its swings, wave (duty 0.75) only at the switch frames
    assert (down["crawl"] == 4).mean() > 2 * (down["wave"] == 4).mean()
    # trot: only diagonal pairs; walk: three-foot phases between the diagonal pairs
    _, _, trot = played["trot"]
    pairs = trot[down["trot"] == 2]
    diag = np.array([True, False, False, True])
    assert (down["trot"] == 2).mean() > 0.85
    assert np.all((pairs == diag).all(axis=1) | (pairs == ~diag).all(axis=1))
    assert (down["walk"] == 3).mean() > 0.2 and (down["walk"] == 2).mean() > 0.4
    # leap: a bound (front pair, hind pair) with flight phases. Playback puts the lowest foot on
    # the floor, so the flight is read from the clip's stance schedule (as the full features are).
    from smsl_train.cassi.expert import stance_schedule
    from smsl_train.env import ExpertMotion

    clip = played["leap"][0]
    leap = stance_schedule(ExpertMotion.from_clip(clip, skill="quadruped"), clip.num_frames, ("FL", "FR", "HL", "HR"))
    assert (leap.sum(axis=1) == 0).mean() > 0.25
    assert np.all(leap[:, 0] == leap[:, 1]) and np.all(leap[:, 2] == leap[:, 3])
    assert not (leap[:, :2].any(axis=1) & leap[:, 2:].any(axis=1)).any()


def test_base_motion_differs_as_named(played):
    height = {n: q[:, 2] for n, (_, q, _) in played.items()}
    # stilt: nearly straight legs, the body highest; wave: the base oscillates the most
    knees = {n: np.abs(c.q[:, 1::2]).mean() for n, (c, _, _) in played.items()}
    assert knees["stilt"] < 1.1 and knees["stilt"] < 0.7 * min(v for n, v in knees.items() if n != "stilt")
    assert height["stilt"].min() > max(height[n].max() for n in GAITS if n != "stilt")
    swing = {n: np.ptp(h) for n, h in height.items()}
    assert swing["wave"] > 0.08 and swing["wave"] > 2 * max(v for n, v in swing.items() if n != "wave")
    assert height["crawl"].mean() < height["trot"].mean()  # crouched


def test_full_features_by_playback_match_the_clip_speeds(played, solo8):
    """Cassi's full features of each clip: the derived forward speed is the keyframe check's
    base speed and the height is the playback's."""
    from smsl_train.cassi.expert import clip_kinematics
    from smsl_train.env import ExpertMotion

    for name, (clip, qpos, _) in played.items():
        kin = clip_kinematics(ExpertMotion.from_clip(clip, skill="quadruped"), solo8)
        assert kin.base_lin_vel[:, 0].mean().item() == pytest.approx(clip.meta["quality"]["base_speed_mps"], rel=0.05)
        planted = kin.planted.any(axis=1)
        assert kin.base_height.numpy()[planted] == pytest.approx(qpos[planted, 2], abs=1e-9)
        # the schedule's planted feet are the playback's feet on the floor
        assert (foot_heights(solo8, qpos)[kin.planted] < CONTACT).all()
        if not planted.all():  # the leap's flights: the body rises on the ballistic arc
            assert name == "leap" and (kin.base_height.numpy()[~planted] > qpos[~planted, 2]).mean() > 0.5
        phi = kin.features("full")
        assert phi.shape == (clip.num_frames, 26) and np.isfinite(phi.numpy()).all()
