"""Clip files: round trip, ROS 2 profile layout, independent readers, foreign files."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from clip_fixtures import PROVENANCE, trot_arrays, trot_clip
from conftest import REPO, shared_path
from mcap.reader import make_reader

from dataset_tools import Clip, load_clip, save_clip
from dataset_tools.clips import cdr
from dataset_tools.clips.mcap_io import (
    METADATA_NAME,
    match_joint_names,
    read_clip_file,
    read_joint_states,
    select_joints,
    write_clip,
)
from dataset_tools.files import InputError

FIXTURES = "data/rosbag2_fixtures"


@pytest.fixture(scope="module")
def clip_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("clips") / "trot.mcap"
    save_clip(trot_clip(300), path)
    return path


@pytest.mark.parametrize("skill", ["trot", None])
def test_round_trip_gives_identical_arrays_and_metadata(tmp_path, skill):
    meta = json.loads(json.dumps(PROVENANCE))  # plain JSON types, as they come back
    meta["extra_key"] = {"nested": [1, 2.5, None, "x"]}
    clip = trot_clip(257, fps=47.3, skill=skill, meta=meta)
    clip.t_ns = clip.t_ns + 1_700_000_000_123_456_789  # absolute epoch times survive too
    path = tmp_path / "clip.mcap"
    save_clip(clip, path)
    back = load_clip(path)
    assert back.robot == clip.robot and back.joint_names == clip.joint_names
    assert back.fps == clip.fps and back.skill == skill and back.meta == meta
    for name in ("t_ns", "q", "base_quat_xyzw"):
        a, b = getattr(clip, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes(), name  # bit-identical


def test_fast_and_generic_paths_agree(clip_path):
    fast, generic = read_clip_file(clip_path), read_clip_file(clip_path, fast=False)
    assert fast.joint_states.reader == "fast" and generic.joint_states.reader == "generic"
    for a, b in ((fast.joint_states, generic.joint_states), (fast.base, generic.base)):
        for name in ("t_ns",):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(fast.joint_states.position, generic.joint_states.position)
    np.testing.assert_array_equal(fast.base.quat_xyzw, generic.base.quat_xyzw)
    a, b = load_clip(clip_path), load_clip(clip_path, fast=False)
    assert a.q.tobytes() == b.q.tobytes() and a.meta == b.meta


def test_file_follows_the_ros2_profile(clip_path, solo8):
    with open(clip_path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert types == {
            "/joint_states": "sensor_msgs/msg/JointState",
            "/tf": "tf2_msgs/msg/TFMessage",
            "/robot_description": "std_msgs/msg/String",
        }
        assert all(c.message_encoding == "cdr" for c in topics.values())
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        counts = summary.statistics.channel_message_counts
        assert counts[topics["/joint_states"].id] == 300 and counts[topics["/tf"].id] == 300
        assert counts[topics["/robot_description"].id] == 1
        (record,) = [m.metadata for m in reader.iter_metadata() if m.name == METADATA_NAME]
        (urdf,) = list(reader.iter_attachments())
    assert record["robot"] == "solo8" and record["frame_count"] == "300" and record["quaternion_order"] == "xyzw"
    assert json.loads(record["joint_names"]) == list(solo8.joint_names)
    assert record["urdf_sha256"] == solo8.urdf_sha256 == hashlib.sha256(urdf.data).hexdigest()
    assert record["licence"] == "CC0-1.0" and json.loads(record["source"])["file"] == "trot.csv"
    assert "/" not in json.dumps(json.loads(record["source"])["file"])


def test_rosbags_and_mcap_ros2_decode_the_same_values(clip_path, solo8):
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    clip = load_clip(clip_path)
    with open(clip_path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        pos, quat, stamps, names = [], [], [], set()
        for _, ch, _msg, dec in reader.iter_decoded_messages():
            if ch.topic == "/joint_states":
                pos.append(dec.position)
                names.add(tuple(dec.name))
                stamps.append(dec.header.stamp.sec * 10**9 + dec.header.stamp.nanosec)
            elif ch.topic == "/tf":
                tr = dec.transforms[0]  # then the per-link transforms (test_link_tf.py)
                assert (tr.header.frame_id, tr.child_frame_id) == ("odom", "base_link")
                r = tr.transform.rotation
                quat.append([r.x, r.y, r.z, r.w])
            else:
                assert dec.data == solo8.urdf_text
    assert names == {solo8.joint_names}
    np.testing.assert_array_equal(np.array(pos), clip.q)
    np.testing.assert_array_equal(np.array(quat), clip.base_quat_xyzw)
    np.testing.assert_array_equal(np.array(stamps), clip.t_ns)

    with AnyReader([Path(clip_path)]) as ar:
        conns = {c.topic: c for c in ar.connections}
        qos = conns["/robot_description"].ext.offered_qos_profiles
        assert qos and qos[0].durability.name == "TRANSIENT_LOCAL"
        assert conns["/joint_states"].ext.offered_qos_profiles[0].durability.name == "VOLATILE"
        pos, quat, logt = [], [], []
        for con, t, raw in ar.messages(connections=[conns["/joint_states"], conns["/tf"]]):
            msg = ar.deserialize(raw, con.msgtype)
            if con.topic == "/joint_states":
                assert tuple(msg.name) == solo8.joint_names
                pos.append(msg.position)
                logt.append(t)
            else:
                q = msg.transforms[0].transform.rotation
                quat.append([q.x, q.y, q.z, q.w])
    np.testing.assert_array_equal(np.array(pos), clip.q)
    np.testing.assert_array_equal(np.array(quat), clip.base_quat_xyzw)
    np.testing.assert_array_equal(np.array(logt), clip.t_ns)


def test_save_is_atomic_and_checks_its_input(tmp_path, solo8):
    path = tmp_path / "keep.mcap"
    save_clip(trot_clip(60), path)
    before = path.read_bytes()
    bad = trot_clip(60, meta={"licence": "MIT", "not_json": object()})
    with pytest.raises(InputError, match="JSON"):
        save_clip(bad, path)
    with pytest.raises(InputError, match="without directories"):
        save_clip(trot_clip(60, meta={"source": {"file": "/home/me/secret/run.csv"}}), path)
    swapped = trot_clip(60)
    swapped.joint_names = swapped.joint_names[::-1]
    with pytest.raises(InputError, match="joint order"):
        save_clip(swapped, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mcap"]  # no temporary left behind


@pytest.mark.parametrize(
    "change, problem",
    [
        (dict(q=np.zeros((10, 7))), "q has shape"),
        (dict(t_ns=np.array([0, 1, 1, 2, 3, 4, 5, 6, 7, 8])), "not strictly increasing at frame 2"),
        (dict(t_ns=np.linspace(0, 1, 10)), "integer nanoseconds"),
        (dict(fps=0.0), "fps must be positive"),
        (dict(base_quat_xyzw=np.full((10, 4), np.nan)), "base_quat_xyzw is not finite at frame 0"),
    ],
)
def test_clip_invariants(change, problem, solo8):
    t_ns, q, quat = trot_arrays(10)
    fields = dict(robot="solo8", joint_names=solo8.joint_names, fps=50.0, t_ns=t_ns, q=q, base_quat_xyzw=quat)
    fields.update(change)
    with pytest.raises(InputError, match=problem):
        Clip(**fields)


def _write_foreign(path: Path, frames: list[tuple[int, list[str], list[float], list[float]]]) -> None:
    """A JointState bag written with mcap_ros2's writer: another tool, not ours."""
    from mcap_ros2.writer import Writer

    from dataset_tools.clips.mcap_io import SCHEMAS

    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("sensor_msgs/msg/JointState", SCHEMAS["sensor_msgs/msg/JointState"])
        for t, names, pos, vel in frames:
            msg = {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": ""},
                "name": names,
                "position": pos,
                "velocity": vel,
                "effort": [],
            }
            w.write_message("/robot/joint_states", schema, msg, log_time=t, publish_time=t)
        w.finish()


def test_generic_reader_maps_foreign_joint_names(tmp_path, solo8):
    robot = list(solo8.joint_names)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, (40, 8))
    shuffled = [robot[i] for i in (7, 0, 5, 2, 4, 3, 6, 1)]
    order = [robot.index(n) for n in shuffled]
    frames = [
        (i * 20_000_000, shuffled + ["head_pan"], list(q[i, order]) + [9.0], list(-q[i, order]) + [0.0])
        for i in range(40)
    ]
    path = tmp_path / "foreign.mcap"
    _write_foreign(path, frames)
    log = read_joint_states(path)
    assert log.topic == "/robot/joint_states" and log.reader == "generic" and not log.names_vary
    assert log.names == tuple(shuffled + ["head_pan"])
    got, match = select_joints(log, solo8.joint_names)
    np.testing.assert_array_equal(got, q)
    assert match.extra == ("head_pan",) and match.reordered and match.complete
    assert "extra (ignored) head_pan" in match.describe()
    np.testing.assert_array_equal(log.velocity[:, :8], -q[:, order])
    np.testing.assert_array_equal(log.t_ns, np.arange(40) * 20_000_000)

    # a subset, with the name set changing mid-log
    subset = [
        (i * 20_000_000, robot[:7] if i >= 10 else robot, list(q[i, :7] if i >= 10 else q[i]), []) for i in range(20)
    ]
    _write_foreign(path, subset)
    log = read_joint_states(path)
    assert log.names_vary and log.first_name_change == 10 and log.velocity is None
    got, match = select_joints(log, solo8.joint_names)
    assert np.isnan(got[10:, 7]).all() and np.array_equal(got[:10], q[:10])
    assert match_joint_names(robot[:7], robot).missing == ("HR_KFE",)
    with pytest.raises(InputError, match="not an smsl clip.*JointState topic"):
        load_clip(path)


def test_cdr_joint_state_big_endian_and_velocity():
    msg = cdr.encode_joint_state(3, 5, ["a", "bb"], [1.0, -2.0], velocity=[0.5, 0.25], frame_id="x")
    dec = cdr.decode_joint_state(msg)
    assert dec.names == ["a", "bb"] and dec.stamp_ns == 3_000_000_005 and dec.frame_id == "x"
    np.testing.assert_array_equal(dec.position, [1.0, -2.0])
    np.testing.assert_array_equal(dec.velocity, [0.5, 0.25])
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state(msg[:-9])


def _fixtures():
    root = shared_path(FIXTURES)
    return sorted(root.rglob("*.mcap"))


def test_rosbag2_fixtures_are_opened_or_rejected_with_a_reason():
    files = _fixtures()
    assert len(files) == 9
    for path in files:
        with pytest.raises(InputError) as exc:
            read_joint_states(path)
        assert str(path) in str(exc.value) and "no sensor_msgs/msg/JointState topic; topics:" in str(exc.value)
        assert "\n" not in str(exc.value)
        with pytest.raises(InputError, match="not an smsl clip"):
            load_clip(path)


def test_validate_cli_on_rosbag2_fixtures_reports_reasons_without_traceback():
    files = {p.name: p for p in _fixtures()}
    proc = subprocess.run(
        [sys.executable, "-m", "dataset_tools.cli", "validate", "--json", *map(str, files.values())],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr == ""
    reports = {Path(r["path"]).name: {f["id"] for f in r["findings"]} for r in json.loads(proc.stdout)}
    assert all("topics.missing" in ids and "meta.missing" in ids for ids in reports.values())
    assert "encoding.message" in reports["wrong_rmw_test_0.mcap"]
    assert "encoding.schema_unparsable" in reports["bag_with_topics_and_service_events.mcap"]
    assert "encoding.schema_unparsable" not in reports["talker.mcap"]


def test_mcap_ros2_parser_noise_is_silenced():
    from dataset_tools.clips.validate import validate_file

    path = shared_path(
        FIXTURES + "/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events/"
        "bag_with_topics_and_service_events.mcap"
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        validate_file(path)
    assert out.getvalue() == ""


def test_write_clip_rejects_times_ros_cannot_carry(tmp_path, solo8):
    t_ns, q, quat = trot_arrays(5)
    with pytest.raises(InputError, match="int32 seconds"):
        write_clip(
            tmp_path / "x.mcap",
            robot="solo8",
            joint_names=solo8.joint_names,
            fps=50.0,
            t_ns=t_ns - 10**9,
            q=q,
            base_quat_xyzw=quat,
            urdf_text="<robot/>",
        )
    assert not list(tmp_path.iterdir())


def test_many_small_chunks_and_irregular_records(tmp_path, solo8):
    """Chunks that split the JointState/TF pattern anywhere still decode on the fast path."""
    from dataset_tools.clips.mcap_scan import record_offsets, scan

    t_ns, q, quat = trot_arrays(500)
    path = tmp_path / "small_chunks.mcap"
    write_clip(path, robot="solo8", joint_names=solo8.joint_names, fps=50.0, t_ns=t_ns, q=q, base_quat_xyzw=quat,
               urdf_text=solo8.urdf_text, chunk_size=3000)
    s = scan(path)
    assert len(s.chunks) > 40 and not s.problems
    clip = load_clip(path)
    assert read_clip_file(path).joint_states.reader == "fast"
    assert clip.q.tobytes() == q.tobytes() and clip.base_quat_xyzw.tobytes() == quat.tobytes()
    # record walk over a buffer of records with random lengths = a plain Python walk
    rng = np.random.default_rng(0)
    buf, starts = bytearray(), []
    for _ in range(300):
        n = int(rng.choice([24, 24, 24, 40, 31]))  # mostly periodic, with interruptions
        starts.append(len(buf))
        channel = (n % 7).to_bytes(2, "little")  # a channel per record size, as in a real clip
        buf += bytes([5]) + n.to_bytes(8, "little") + channel + bytes(rng.integers(0, 255, n - 2, dtype=np.uint8))
    np.testing.assert_array_equal(record_offsets(bytes(buf)), starts)


def test_same_clip_gives_the_same_bytes(tmp_path):
    """No wall-clock time in the file: a clip's sha256 identifies its content."""
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    save_clip(trot_clip(80), a)
    save_clip(trot_clip(80), b)
    assert a.read_bytes() == b.read_bytes()
