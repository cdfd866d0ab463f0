"""The base-trajectory stage against ground truth: a trot whose base estimate is off sideways
(and up) by a few cm, so that the planar legs cannot reach the planted feet from it; the stage
moves the base back, holds the planted feet still at their true points, and the clip passes the
gates. The real Labrador capture converts and validates with the stage on."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO, shared_path
from retarget_helpers import SOLO, solo8_skeleton_map, trot

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.files import InputError
from dataset_tools.retarget.base_trajectory import BaseOptConfig, optimise_base
from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.retarget.kinematics import RobotKinematics, matrix_to_quat, robot_keypoints
from dataset_tools.retarget.leg_ik import LegIK

FPS = 50.0


def _offset(t):
    """The estimate's error: 3 cm sideways plus a 1 cm sway, 2 cm up."""
    return np.c_[np.zeros_like(t), 0.03 + 0.01 * np.sin(2 * np.pi * t / 1.3), np.full_like(t, 0.02)]


@pytest.fixture(scope="module")
def walk():
    return trot(period=0.6, stride=0.16, lift=0.06, fps=FPS)


@pytest.mark.parametrize("mode", ["clip", "window"])
def test_an_offset_base_estimate_is_moved_back_under_the_planted_feet(walk, mode):
    g, kin = walk, RobotKinematics(SOLO)
    est = g.base + _offset(g.t)
    rot = np.tile(np.eye(3), (len(g.t), 1, 1))
    warm = LegIK.from_robot(SOLO).solve(g.feet - est[:, None]).q  # planar legs from the estimate
    level = matrix_to_quat(rot)
    assert np.linalg.norm(kin.feet(est, level, warm) - g.feet, axis=-1)[g.stance].max() > 0.03
    res, step = optimise_base(kin, SOLO.validation_limits, g.feet, g.stance, est, rot, est, rot, warm, FPS,
                              BaseOptConfig(mode=mode, foot_radius=SOLO.foot_radius))
    feet = kin.feet(res.base_pos, matrix_to_quat(res.base_rot), res.q)
    err = np.linalg.norm(feet - g.feet, axis=-1)
    print(f"{mode}: stance feet within {err[g.stance].max() * 1e3:.3f} mm, planted feet move "
          f"{res.stance_move_max_m:.1e} m, base y {np.abs(res.base_pos[:, 1] - g.base[:, 1]).max() * 1e3:.3f} mm, "
          f"{step['ms_per_frame']:.1f} ms/frame")
    assert err[g.stance].max() < 1e-3 and res.stance_move_max_m < 1e-6
    assert np.sqrt(np.mean(err[~g.stance] ** 2)) < 1e-3  # swing feet follow too
    # Sideways and along: back on the true base; up: the legs reach from there, so the estimate's
    # height (2 cm up) is kept (a foot position cannot tell a higher base from more bent legs).
    assert np.abs(res.base_pos[:, :2] - g.base[:, :2]).max() < 1e-3
    assert np.abs(res.base_pos[:, 2] - est[:, 2]).max() < 1e-3
    assert np.abs(res.base_rot - rot).max() < 0.02
    assert step["stance_move_max_m"] == res.stance_move_max_m and len(step["iterations"]) == (1 if mode == "clip" else 3)


def _turned(g, axis: str, degrees: float):
    """The estimate's orientation turned about one base axis; the legs solved from it."""
    from scipy.spatial.transform import Rotation

    rot = np.tile(Rotation.from_euler(axis, degrees, degrees=True).as_matrix(), (len(g.t), 1, 1))
    local = np.einsum("tji,tlj->tli", rot, g.feet - g.base[:, None])
    return rot, LegIK.from_robot(SOLO).solve(local).q


@pytest.mark.parametrize("axis", ["z", "x", "y"])
def test_an_orientation_error_in_the_estimate(walk, axis):
    """Planar legs see the base's heading but not all of its tilt. Yaw turns the leg planes
    away from the planted feet: the stage turns the base back. Roll moves the feet sideways
    like a sideways shift of the base: the stage shifts the base (the orientation from the body
    points is trusted more). Pitch keeps every foot in its leg's plane: nothing to correct."""
    from scipy.spatial.transform import Rotation

    g, kin = walk, RobotKinematics(SOLO)
    rot, warm = _turned(g, axis, 4.0)
    before = np.linalg.norm(kin.feet(g.base, matrix_to_quat(rot), warm) - g.feet, axis=-1)[g.stance].max()
    res, _ = optimise_base(kin, SOLO.validation_limits, g.feet, g.stance, g.base, rot, g.base, rot, warm, FPS,
                           BaseOptConfig(mode="clip", foot_radius=SOLO.foot_radius))
    after = np.linalg.norm(kin.feet(res.base_pos, matrix_to_quat(res.base_rot), res.q) - g.feet, axis=-1)[g.stance]
    left = np.degrees(np.linalg.norm(Rotation.from_matrix(res.base_rot).as_rotvec(), axis=1)).max()
    shift = np.abs(res.base_pos - g.base).max()
    print(f"{axis} 4 deg: stance feet {before * 1e3:.2f} -> {after.max() * 1e3:.3f} mm, {left:.2f} deg left, "
          f"base moved {shift * 1e3:.2f} mm")
    assert res.stance_move_max_m < 1e-6  # the hard constraint holds in every case
    if axis == "z":  # 4 deg at the hips' 0.19 m: about 2 cm off. The pull to the locked points (3/m)
        # against the pull to the estimate's orientation (0.3/rad) leaves about a tenth of the error.
        assert before > 0.015 and after.max() < 0.15 * before and left < 0.15 * 4.0 and shift < 2e-3
    elif axis == "x":  # the feet 0.25 m below the base move 1.7 cm sideways: fixed by a base shift
        assert before > 0.01 and after.max() < 0.1 * before and left > 0.9 * 4.0 and shift > 0.01
    else:
        assert before < 1e-6 and after.max() < 1e-6 and abs(left - 4.0) < 1e-3 and shift < 1e-6


def _shifted_keypoints(g):
    """Keypoints of the truth with the hip and knee points moved by the estimate's error."""
    seq = robot_keypoints(SOLO, g.t, g.base, np.tile([0.0, 0.0, 0.0, 1.0], (len(g.t), 1)), g.q)
    pos = seq.positions.copy()
    for j, name in enumerate(seq.names):
        if not name.endswith("_FOOT"):
            pos[:, j] += _offset(g.t) * [1, 1, 0]
    return KeypointSeq(seq.names, seq.t, pos, seq.confidence)


def test_convert_with_the_stage_keeps_stance_feet_still(walk, tmp_path, capsys):
    _shifted_keypoints(walk).save(tmp_path / "walk.npz")
    (tmp_path / "map.toml").write_text(solo8_skeleton_map("m", "z"))

    def convert(*extra):
        out = tmp_path / f"walk{'_'.join(extra)}.mcap"
        rc = main(["convert", str(tmp_path / "walk.npz"), "--mapping", str(tmp_path / "map.toml"), "-o", str(out),
                   "--lateral", "absolute", "--force", *extra])
        assert rc == 0, capsys.readouterr().err
        return load_clip(out), out

    # Planar legs from the estimate: the planted feet follow its sway sideways.
    planar, _ = convert("--ik", "analytic")
    body, _ = convert("--ik", "body")
    after, out = convert("--ik", "analytic", "--base-opt", "clip")
    skate = {name: c.meta["quality"]["stance_skate_mean_mps"] for name, c in
             (("analytic", planar), ("body", body), ("analytic + base-opt clip", after))}
    print("stance skate (cm/s): " + ", ".join(f"{k} {v * 100:.4f}" for k, v in skate.items()))
    assert skate["analytic"] > 0.02 and skate["analytic + base-opt clip"] < min(0.002, skate["body"] / 10)
    assert after.meta["quality"]["failures"] == [] and main(["validate", str(out)]) == 0
    (step,) = [s for s in after.meta["source"]["processing"] if s["stage"] == "base_trajectory"]
    assert step["mode"] == "clip" and step["stance_move_max_m"] < 1e-4


def test_labrador_converts_and_validates_with_the_stage_on(tmp_path, capsys):
    bvh = shared_path("data/labrador_mocap/dog_quad_walkrun_007_first240.bvh")
    for mode in ("window", "clip"):
        out = tmp_path / f"dog_{mode}.mcap"
        assert main(["convert", str(bvh), "--mapping", str(REPO / "examples/labrador_solo8.toml"), "-o", str(out),
                     "--base-opt", mode]) == 0, capsys.readouterr().err
        quality = load_clip(out).meta["quality"]
        assert quality["failures"] == [] and quality["stance_skate_mean_mps"] < 0.002
        assert main(["validate", str(out)]) == 0


def test_an_unknown_mode_is_an_input_error(walk):
    g, kin = walk, RobotKinematics(SOLO)
    rot = np.tile(np.eye(3), (len(g.t), 1, 1))
    with pytest.raises(InputError, match="unknown base optimisation mode 'sideways'"):
        optimise_base(kin, SOLO.validation_limits, g.feet, g.stance, g.base, rot, g.base, rot, g.q, FPS,
                      BaseOptConfig(mode="sideways"))
