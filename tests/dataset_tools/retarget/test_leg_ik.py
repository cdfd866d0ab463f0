"""The analytic planar-leg IK against Pinocchio forward kinematics, and the knee branch fact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import robots
from dataset_tools.retarget import LegIK
from robots import RobotDescriptionError


@pytest.fixture(scope="module")
def ik(solo8):
    return LegIK.from_robot(solo8)


def _pinocchio_feet(robot, q):
    """(T, 4, 3) foot frames in the base frame by Pinocchio FK (base at the origin, identity)."""
    model = robot.pinocchio_model()
    data = model.createData()
    ids = [model.getFrameId(f) for f in robot.foot_frames]
    out = np.empty((len(q), 4, 3))
    for t, qt in enumerate(q):
        pin.framesForwardKinematics(model, data, np.concatenate([np.zeros(3), [0, 0, 0, 1], qt]))
        out[t] = [data.oMf[i].translation for i in ids]
    return out


def _random_poses(robot, rng, n, branch_sign):
    lim = robot.validation_limits
    q = rng.uniform(lim.lower, lim.upper, (n, robot.num_joints))
    kfe = q[:, 1::2]
    # Away from the straight leg (|KFE| > 0.05 rad), where the branch is well defined.
    q[:, 1::2] = branch_sign * np.clip(np.abs(kfe), 0.05, None)
    return q


def test_geometry_comes_from_the_urdf(ik, solo8):
    assert [leg.name for leg in ik.legs] == ["FL", "FR", "HL", "HR"]
    assert [leg.knee_branch for leg in ik.legs] == list(solo8.knee_branch) == [-1, -1, -1, -1]
    fl = ik.leg("FL")
    assert fl.hip == pytest.approx([0.19, 0.1046, 0.0])
    assert fl.thigh_length == pytest.approx(0.16) and fl.shin_length == pytest.approx(0.16)
    assert fl.lateral_offset == pytest.approx(0.03745 + 0.008)
    assert ik.leg("HR").lateral_offset == pytest.approx(-(0.03745 + 0.008))


def test_ik_inverts_pinocchio_fk_to_1e9(ik, solo8):
    rng = np.random.default_rng(7)
    q = _random_poses(solo8, rng, 300, -1)
    feet = _pinocchio_feet(solo8, q)
    assert np.abs(ik.foot_positions(q) - feet).max() < 1e-12  # our FK agrees with Pinocchio
    res = ik.solve(feet)
    assert np.abs(res.q - q).max() < 1e-9
    assert np.abs(_pinocchio_feet(solo8, res.q) - feet).max() < 1e-9
    assert res.max_lateral_residual < 1e-12 and res.max_reach_residual == 0.0


def test_other_knee_branch_gives_the_mirrored_solution(ik, solo8):
    rng = np.random.default_rng(8)
    q = _random_poses(solo8, rng, 100, +1)
    feet = _pinocchio_feet(solo8, q)
    flipped = LegIK(tuple(dataclasses.replace(leg, knee_branch=+1) for leg in ik.legs), solo8.num_joints)
    assert np.abs(flipped.solve(feet).q - q).max() < 1e-9
    # The robot's own branch reaches the same feet with the knees bent the other way.
    own = ik.solve(feet)
    assert np.all(own.q[:, 1::2] < 0)
    assert np.abs(_pinocchio_feet(solo8, own.q) - feet).max() < 1e-9


def test_lateral_and_reach_residuals_are_reported(ik, solo8):
    q = np.tile(solo8.default_pose, (1, 1))
    feet = _pinocchio_feet(solo8, q)
    shifted = feet.copy()
    shifted[:, :, 1] += 0.02  # 2 cm off every leg's plane
    res = ik.solve(shifted)
    assert res.lateral_residual == pytest.approx(np.full((1, 4), 0.02))
    assert np.abs(res.q - q).max() < 1e-9  # the in-plane part is still met
    far = feet.copy()
    far[0, 0] = ik.leg("FL").hip + [0.0, ik.leg("FL").lateral_offset, -0.40]  # 8 cm beyond the stretched leg
    res = ik.solve(far)
    assert res.reach_residual[0, 0] == pytest.approx(0.40 - 0.32)
    assert res.q[0, 1] == pytest.approx(0.0, abs=1e-12)  # stretched
    foot = ik.foot_positions(res.q)[0, 0]
    assert foot == pytest.approx(ik.leg("FL").hip + [0.0, ik.leg("FL").lateral_offset, -0.32])


def test_unsolved_legs_keep_their_joint_values(ik, solo8):
    q_init = np.tile(solo8.default_pose + 0.1, (2, 1))
    feet = _pinocchio_feet(solo8, np.tile(solo8.default_pose, (2, 1)))
    res = ik.solve(feet, q_init=q_init, legs=("HL", "HR"))
    assert res.q[:, :4] == pytest.approx(q_init[:, :4])
    assert res.q[:, 4:] == pytest.approx(np.tile(solo8.default_pose[4:], (2, 1)), abs=1e-9)


def test_knee_branch_must_match_the_default_pose(tmp_path, solo8):
    text = solo8.description_file.read_text()
    path = tmp_path / "solo8.toml"
    path.write_text(text.replace("knee_branch = [-1, -1, -1, -1]", "knee_branch = [-1, -1, 1, -1]"))
    with pytest.raises(RobotDescriptionError, match="knee_branch \\+1 for HL disagrees with the default pose"):
        robots.load("solo8", path)
    path.write_text(text.replace("knee_branch = [-1, -1, -1, -1]", "knee_branch = [-1, -1, 0, -1]"))
    with pytest.raises(RobotDescriptionError, match="must be \\+1 or -1"):
        robots.load("solo8", path)
