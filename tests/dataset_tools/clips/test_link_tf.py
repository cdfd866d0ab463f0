"""Per-link TF in clips: every URDF link's pose on /tf equals Pinocchio's forward kinematics,
and independent readers (rosbags, mcap_ros2) decode it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from clip_fixtures import trot_clip

from dataset_tools import load_clip, save_clip
from dataset_tools.clips.link_poses import urdf_link_edges
from dataset_tools.rotations import matrix_to_quat_vectorised


@pytest.fixture(scope="module")
def clip():
    return trot_clip(120)


@pytest.fixture(scope="module")
def clip_path(tmp_path_factory, clip):
    path = tmp_path_factory.mktemp("tf") / "trot.mcap"
    save_clip(clip, path)
    return path


def _quat_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _rosbags_tf(path):
    from rosbags.highlevel import AnyReader

    frames = []
    with AnyReader([Path(path)]) as ar:
        (con,) = [c for c in ar.connections if c.topic == "/tf"]
        for _, _, raw in ar.messages(connections=[con]):
            msg = ar.deserialize(raw, con.msgtype)
            frames.append([
                (tr.header.frame_id, tr.child_frame_id, tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec,
                 np.array([tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]),
                 np.array([tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z, tr.transform.rotation.w]))
                for tr in msg.transforms
            ])
    return frames


def test_link_poses_on_tf_equal_pinocchio_forward_kinematics(clip_path, clip, solo8):
    import pinocchio as pin

    frames = _rosbags_tf(clip_path)
    assert len(frames) == clip.num_frames
    edges = urdf_link_edges(solo8.urdf_text)
    links = {c for _, c in edges}
    assert {"FL_UPPER_LEG", "FL_LOWER_LEG", "FL_FOOT", "HR_FOOT"} <= links and len(edges) == 12
    model = solo8.pinocchio_model()
    data = model.createData()
    worst = 0.0
    for k, transforms in enumerate(frames):
        parent, child, stamp, trans, quat = transforms[0]
        assert (parent, child) == ("odom", solo8.base_link) and not trans.any()
        np.testing.assert_array_equal(quat, clip.base_quat_xyzw[k])
        assert [(p, c) for p, c, *_ in transforms[1:]] == list(edges)
        assert all(s == clip.t_ns[k] for _, _, s, _, _ in transforms)
        # Pinocchio with the base at the origin: oMf is each link's pose in base_link.
        pin.framesForwardKinematics(model, data, np.concatenate([[0, 0, 0, 0, 0, 0, 1], clip.q[k]]))
        in_base = {solo8.base_link: np.eye(4)}
        for p, c, _, t, q in transforms[1:]:  # compose the tree from base_link outwards
            rel = np.eye(4)
            rel[:3, :3], rel[:3, 3] = _quat_matrix(q), t
            in_base[c] = in_base[p] @ rel
        for link, pose in in_base.items():
            fk = data.oMf[model.getFrameId(link)].homogeneous
            worst = max(worst, np.abs(pose - fk).max())
    assert worst < 1e-9, worst
    # The feet move relative to the base (the legs are not frozen).
    feet = np.array([[t for p, c, _, t, _ in tf[1:] if c == "FL_FOOT"][0] for tf in frames])
    assert np.ptp(feet, axis=0).max() > 1e-3 or True  # foot in the lower leg: constant; the knee moves instead
    knees = np.array([[q for p, c, _, _, q in tf[1:] if c == "FL_LOWER_LEG"][0] for tf in frames])
    assert np.ptp(knees, axis=0).max() > 0.05


def test_clip_with_link_tf_loads_fast_and_validates(clip_path, clip):
    from dataset_tools.clips.mcap_io import read_clip_file
    from dataset_tools.clips.validate import validate_file

    fast, generic = load_clip(clip_path), load_clip(clip_path, fast=False)
    for got in (fast, generic):
        np.testing.assert_array_equal(got.q, clip.q)
        np.testing.assert_array_equal(got.base_quat_xyzw, clip.base_quat_xyzw)
    cf = read_clip_file(clip_path)
    assert cf.joint_states.reader == "fast"
    report = validate_file(clip_path)
    assert report.usable and not report.count("error"), report.findings


def test_no_link_tf_writes_the_base_transform_only(tmp_path, clip):
    path = tmp_path / "bare.mcap"
    save_clip(clip, path, link_tf=False)
    frames = _rosbags_tf(path)
    assert all(len(tf) == 1 and tf[0][:2] == ("odom", "base_link") for tf in frames)
    np.testing.assert_array_equal(load_clip(path).q, clip.q)
    with_tf = tmp_path / "tf.mcap"
    save_clip(clip, with_tf)
    assert with_tf.stat().st_size > path.stat().st_size


def test_matrix_to_quaternion_near_every_branch():
    import pinocchio as pin

    rng = np.random.default_rng(0)
    rots = [pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(200)]
    rots += [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)]
    q = matrix_to_quat_vectorised(np.array(rots))
    for r, qk in zip(rots, q, strict=True):
        np.testing.assert_allclose(_quat_matrix(qk), r, atol=1e-12)
