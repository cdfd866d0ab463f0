"""smsl-dataset convert: bags (MCAP, sqlite3, with/without metadata.yaml, split), CSV, NPZ,
mapping files, and bad input, against the known truth of tests/helpers/log_fixtures.py."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import shared_path
from log_fixtures import SOLO8, T0_NS, q_true, quat_true, write_bag, write_csv

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.files import InputError
from dataset_tools.logs.log_to_clips import ConvertOptions, convert_log
from dataset_tools.logs.processing import ProcessingConfig, Segment

NO_TRIM = ProcessingConfig(trim_still=False)


def _truth_error(clip):
    """Joint RMSE (rad) and largest base quaternion error against the fixture's truth."""
    t = clip.meta["source"]["time_range_s"][0] + clip.t_s
    return float(np.sqrt(np.mean((clip.q - q_true(t)) ** 2))), float(np.abs(clip.base_quat_xyzw - quat_true(t)).max())


def _steps(clip):
    return {s["step"]: s for s in clip.meta["source"]["processing"]}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    facts = {st: write_bag(root / st, st) for st in ("mcap", "sqlite3")}
    return root, facts


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_with_shuffled_names_imu_gap_and_duplicates_matches_truth(bags, tmp_path, storage):
    root, facts = bags
    result = convert_log(root / storage, tmp_path / "out", ConvertOptions(processing=NO_TRIM))
    assert [p.name for p in result.written] == [f"{storage}_01.mcap", f"{storage}_02.mcap"]
    first, second = (load_clip(p) for p in result.written)
    # split at the gap (no samples in [3.0, 3.5) s): the first clip ends on the last 50 Hz frame before it
    assert first.meta["source"]["time_range_s"] == [0.0, 2.98]
    assert second.meta["source"]["time_range_s"] == [3.5, 6.0]
    for clip in (first, second):
        assert clip.fps == 50.0 and np.all(np.diff(clip.t_ns) == 20_000_000) and clip.t_ns[0] == 0
        rmse, qerr = _truth_error(clip)
        assert rmse < 1e-6 and qerr < 1e-9
        steps = _steps(clip)
        assert steps["sort"]["samples_out_of_order"] >= facts[storage]["swaps"]
        assert steps["dedupe"]["dropped"] == facts[storage]["duplicates"]
        assert steps["gaps"]["split_at_s"] == [[2.998, 3.5]]
        assert steps["base_orientation"]["source"] == "/imu/data (sensor_msgs/msg/Imu)"
        assert clip.meta["source"]["reader"]["topic"] == "/joint_states"
        assert clip.meta["source"]["format"] == f"rosbag2-{storage}"
    assert all(r.count("error") == 0 for r in result.reports)


def test_bag_without_metadata_single_files_and_split_files_give_the_same_clips(bags, tmp_path):
    root, _ = bags
    ref = [
        load_clip(p) for p in convert_log(root / "mcap", tmp_path / "ref", ConvertOptions(processing=NO_TRIM)).written
    ]
    # one storage file on its own (no metadata.yaml next to it), both storages
    for storage, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        single = tmp_path / f"single{suffix}"
        shutil.copy(root / storage / f"{storage}{suffix}", single)
        got = [
            load_clip(p)
            for p in convert_log(single, tmp_path / f"s_{storage}", ConvertOptions(processing=NO_TRIM)).written
        ]
        assert len(got) == 2 and all(np.array_equal(a.q, b.q) for a, b in zip(got, ref, strict=True))
    # a bag split over two files: with its metadata.yaml, and as a bare folder
    split = tmp_path / "split"
    write_bag(tmp_path / "part0", "mcap", times=(0.0, 3.2))
    write_bag(tmp_path / "part1", "mcap", times=(3.2, 6.0), duplicates=2)
    split.mkdir()
    shutil.copy(tmp_path / "part0" / "part0.mcap", split / "split_0.mcap")
    shutil.copy(tmp_path / "part1" / "part1.mcap", split / "split_1.mcap")
    got = [load_clip(p) for p in convert_log(split, tmp_path / "o1", ConvertOptions(processing=NO_TRIM)).written]
    assert [c.num_frames for c in got] == [c.num_frames for c in ref]
    assert all(_truth_error(c)[0] < 1e-6 for c in got)
    assert _steps(got[0])["dedupe"]["dropped"] == 7 + 2  # both parts' duplicates (3.2 s lies in the gap)
    assert _steps(got[0])["base_orientation"]["duplicates_dropped"] == 1  # the IMU sample at 3.2 s is in both
    assert got[0].meta["source"]["reader"]["files"] == ["split_0.mcap", "split_1.mcap"]
    (split / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
        "  relative_file_paths: [split_0.mcap, split_1.mcap]\n"
    )
    got2 = [load_clip(p) for p in convert_log(split, tmp_path / "o2", ConvertOptions(processing=NO_TRIM)).written]
    assert all(np.array_equal(a.q, b.q) for a, b in zip(got, got2, strict=True))
    assert got2[0].meta["source"]["reader"]["files_found_by"] == "metadata.yaml"


def test_several_joint_state_topics_are_listed_and_topic_chooses(tmp_path):
    write_bag(tmp_path / "two", "mcap", duration_s=2.0, gap_s=None, extra_joint_topic=True, imu_hz=None)
    with pytest.raises(InputError, match=r"several .*JointState topics \(/joint_states, /other_joints\)"):
        convert_log(tmp_path / "two", tmp_path / "o.mcap")
    result = convert_log(
        tmp_path / "two", tmp_path / "o.mcap", ConvertOptions(topic="/other_joints", processing=NO_TRIM)
    )
    clip = load_clip(result.written[0])
    assert _truth_error(clip)[0] < 1e-6
    # no orientation source: identity, and the assumption is written down
    assert np.all(clip.base_quat_xyzw == [0, 0, 0, 1])
    assert "assumption" in _steps(clip)["base_orientation"]
    assert clip.meta["quality"]["base_orientation"].startswith("assumed level")


def _mapping_file(path, units="deg"):
    signs = [1, -1, 1, -1, -1, 1, -1, 1]
    offsets = [10.0, -5.0, 0.0, 2.5, -12.0, 7.0, 0.0, 3.0]  # in the mapping's units
    lines = ['robot = "solo8"', f'units = "{units}"', "[joints]"]
    for i, name in enumerate(SOLO8):
        lines.append(f'{name} = {{ source = "enc{i}", sign = {signs[i]}, offset = {offsets[i]} }}')
    path.write_text("\n".join(lines) + "\n")
    return path, np.array(signs, float), np.array(offsets)


def test_csv_with_time_and_a_degree_mapping_with_signs_and_offsets(tmp_path):
    t = np.arange(0, 4.0 + 1e-9, 0.004)  # 250 Hz
    mapping, sign, offset = _mapping_file(tmp_path / "map.toml")
    raw_deg = (q_true(t) / (np.pi / 180) - offset) * sign  # so that q = sign * raw * k + offset * k
    csv = write_csv(
        tmp_path / "log.csv",
        t,
        [f"enc{i}" for i in range(8)] + ["temperature"],
        np.hstack([raw_deg, np.full((t.size, 1), 31.5)]),
    )
    result = convert_log(csv, tmp_path / "clip.mcap", ConvertOptions(mapping=mapping, processing=NO_TRIM))
    assert result.written == [tmp_path / "clip.mcap"]
    clip = load_clip(result.written[0])
    assert np.sqrt(np.mean((clip.q - q_true(clip.t_s)) ** 2)) < 1e-6
    assert clip.meta["source"]["reader"]["ignored_log_joints"] == ["temperature"]
    assert clip.meta["source"]["parameters"]["mapping"]["joints"]["FL_KFE"] == {
        "source": "enc1",
        "sign": -1.0,
        "offset": -5.0,
        "units": "deg",
    }


def test_csv_without_time_needs_fps(tmp_path):
    t = np.arange(0, 3.0 + 1e-9, 0.01)
    csv = write_csv(tmp_path / "notime.csv", None, SOLO8, q_true(t))
    with pytest.raises(InputError, match="no time column .*--fps"):
        convert_log(csv, tmp_path / "c.mcap")
    clip = load_clip(convert_log(csv, tmp_path / "c.mcap", ConvertOptions(fps_in=100.0, processing=NO_TRIM)).written[0])
    assert clip.num_frames == 151 and np.sqrt(np.mean((clip.q - q_true(clip.t_s)) ** 2)) < 1e-6


def test_npz_log_with_base_orientation(tmp_path):
    t = np.arange(0, 2.5 + 1e-9, 0.002)
    np.savez(
        tmp_path / "log.npz",
        names=np.array(SOLO8),
        position=q_true(t),
        t_ns=np.round(t * 1e9).astype(np.int64),
        base_quat_xyzw=quat_true(t),
    )
    clip = load_clip(
        convert_log(tmp_path / "log.npz", tmp_path / "c.mcap", ConvertOptions(processing=NO_TRIM)).written[0]
    )
    rmse, qerr = _truth_error(clip)
    assert rmse < 1e-6 and qerr < 1e-9


def test_segments_skills_trim_and_lowpass(tmp_path):
    t = np.arange(0, 8.0 + 1e-9, 0.002)
    q = q_true(t)
    still = (t < 1.0) | (t > 7.0)  # held still at both ends
    q[t < 1.0] = q_true(np.array([1.0]))[0]
    q[t > 7.0] = q_true(np.array([7.0]))[0]
    np.savez(tmp_path / "log.npz", names=np.array(SOLO8), position=q, t=t)
    trimmed = load_clip(convert_log(tmp_path / "log.npz", tmp_path / "t.mcap").written[0])
    start, end = trimmed.meta["source"]["time_range_s"]
    assert 0.9 < start <= 1.0 and 7.0 <= end < 7.1 and still.any()
    assert _steps(trimmed)["trim_still"]["trimmed_start_s"] == pytest.approx(start, abs=1e-6)

    segs = (Segment.parse("1.5:3.5=trot"), Segment.parse("4.0:6.02=walk"))
    result = convert_log(
        tmp_path / "log.npz", tmp_path / "segs", ConvertOptions(processing=ProcessingConfig(segments=segs))
    )
    assert [p.name for p in result.written] == ["log_01_trot.mcap", "log_02_walk.mcap"]
    trot, walk = (load_clip(p) for p in result.written)
    assert (trot.skill, walk.skill) == ("trot", "walk")
    assert trot.meta["source"]["time_range_s"] == [1.5, 3.5] and walk.meta["source"]["time_range_s"] == [4.0, 6.02]
    assert np.sqrt(np.mean((trot.q - q_true(1.5 + trot.t_s)) ** 2)) < 1e-6

    # zero-phase low-pass: a 9 Hz ripple is removed, the slow motion keeps its phase
    noisy = q + 0.02 * np.sin(2 * np.pi * 9.0 * t)[:, None]
    np.savez(tmp_path / "noisy.npz", names=np.array(SOLO8), position=noisy, t=t)
    opts = ConvertOptions(processing=ProcessingConfig(lowpass_hz=3.0, segments=(Segment(2.0, 6.0),)))
    filt = load_clip(convert_log(tmp_path / "noisy.npz", tmp_path / "f.mcap", opts).written[0])
    err = filt.q - q_true(2.0 + filt.t_s)
    assert np.sqrt(np.mean(err**2)) < 0.004  # ripple 0.014 rad RMS before; phase lag would cost far more
    assert _steps(filt)["lowpass"]["cutoff_hz"] == 3.0


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


def test_incomplete_mapping_gives_one_line_error(tmp_path, capsys):
    t = np.arange(0, 2.0, 0.01)
    csv = write_csv(tmp_path / "log.csv", t, [f"enc{i}" for i in range(7)] + ["hip_x"], q_true(t))
    mapping, _, _ = _mapping_file(tmp_path / "map.toml", "rad")
    code, out, err = _cli(capsys, "convert", csv, "-o", tmp_path / "c.mcap", "--mapping", mapping)
    assert code == 2 and err.count("\n") == 1
    assert "missing enc7 (-> HR_KFE)" in err and "unknown log names: hip_x" in err and str(csv) in err
    # a mapping that names a joint the robot does not have
    mapping.write_text(mapping.read_text().replace("HR_KFE =", "HR_KNEE ="))
    code, _, err = _cli(capsys, "convert", csv, "-o", tmp_path / "c.mcap", "--mapping", mapping)
    assert code == 2 and "without a mapping: HR_KFE" in err and "not joints of the robot: HR_KNEE" in err
    # no mapping file: the log's names must be the robot's
    code, _, err = _cli(capsys, "convert", csv, "-o", tmp_path / "c.mcap")
    assert code == 2 and "missing FL_HFE" in err and "unknown log names: enc0" in err
    assert not list(tmp_path.glob("*.mcap")) and not list(tmp_path.glob(".*"))


def _bad_inputs(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    cases = {}
    with Writer(tmp_path / "empty", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
    cases["empty"] = (tmp_path / "empty", "/joint_states has no messages")
    with Writer(tmp_path / "nothing", version=9, storage_plugin=StoragePlugin.SQLITE3):
        pass
    cases["no topics"] = (tmp_path / "nothing", "no sensor_msgs/msg/JointState topic; topics: none")
    with Writer(tmp_path / "imuonly", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(conn, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
        w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
    cases["no JointState"] = (
        tmp_path / "imuonly",
        "no sensor_msgs/msg/JointState topic; topics: /chatter (std_msgs/msg/String), /imu/data (sensor_msgs/msg/Imu)",
    )
    write_bag(tmp_path / "bag", "mcap", duration_s=1.0, gap_s=None)
    cases["topic not there"] = (tmp_path / "bag", "no sensor_msgs/msg/JointState topic '/imu/data'")
    garbage = tmp_path / "corrupt.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    cases["corrupt mcap"] = (garbage, "corrupt.mcap: ")
    db = tmp_path / "corrupt.db3"
    db.write_bytes(b"SQLite format 3\x00" + b"\x07" * 2000)
    cases["corrupt db3"] = (db, "cannot read as a rosbag2 sqlite3 file")
    t = np.array([0.0, 0.01, 0.02, 0.015, 0.03])
    cases["backwards csv"] = (write_csv(tmp_path / "back.csv", t, SOLO8, q_true(t)), "goes backwards at row 4")
    t = np.arange(0, 2.0, 0.01)
    q = q_true(t)
    q[50, 3] = np.nan
    q[51, :] = np.nan
    cases["nan rows"] = (
        write_csv(tmp_path / "nan.csv", t, SOLO8, q),
        "not numbers (NaN/inf) in 2 samples, the first at sample 50",
    )
    return cases


def test_bad_input_gives_one_line_errors_and_writes_nothing(tmp_path, capsys):
    cases = _bad_inputs(tmp_path)
    out = tmp_path / "out"
    for name, (path, expected) in cases.items():
        argv = ["convert", path, "-o", out] + (["--topic", "/imu/data"] if name == "topic not there" else [])
        code, stdout, err = _cli(capsys, *argv)
        assert code == 2, (name, err)
        assert err.startswith("smsl-dataset: error: ") and err.count("\n") == 1, (name, err)
        assert "Traceback" not in err and expected in err, (name, err)
    assert not out.exists()


def test_clip_with_error_findings_is_refused_unless_forced(tmp_path, capsys):
    t = np.arange(0, 3.0, 0.004)
    q = q_true(t)
    q[:, 1] -= 1.6  # FL_KFE beyond its validation limit (-2.7 rad)
    csv = write_csv(tmp_path / "bad.csv", t, SOLO8, q)
    code, _, err = _cli(capsys, "convert", csv, "-o", tmp_path / "c.mcap")
    assert code == 2 and "joints.limit" in err and "nothing written" in err
    assert not list(tmp_path.glob("*.mcap")) and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    code, out, err = _cli(capsys, "convert", csv, "-o", tmp_path / "c.mcap", "--force")
    assert code == 0 and "joints.limit" in out and (tmp_path / "c.mcap").exists()


def test_real_rosbag2_fixtures_without_joint_states_are_reported(tmp_path, capsys):
    split = shared_path("data/rosbag2_fixtures/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files")
    code, _, err = _cli(capsys, "convert", split, "-o", tmp_path / "o")
    assert code == 2 and "no sensor_msgs/msg/JointState topic; topics: " in err and err.count("\n") == 1
    talker = shared_path("data/rosbag2_fixtures/rosbag2_py/test/resources/mcap/talker")
    code, _, err = _cli(capsys, "convert", talker, "-o", tmp_path / "o")
    assert code == 2 and "/topic (std_msgs/msg/String)" in err


def test_stamps_are_header_stamps_not_log_times(tmp_path):
    # the fixture's log times follow the write order (swaps, duplicates at the end); the clips follow stamps
    facts = write_bag(tmp_path / "b", "sqlite3", duration_s=2.0, gap_s=None, imu_hz=None)
    from dataset_tools.logs.rosbag import read_rosbag

    log = read_rosbag(tmp_path / "b")
    assert log.t_ns.size == facts["t_rel_ns"].size + facts["duplicates"]
    assert np.count_nonzero(np.diff(log.t_ns) < 0) >= facts["swaps"]
    assert set((log.t_ns - T0_NS).tolist()) == set(facts["t_rel_ns"].tolist())


def _split_publisher_bag(path, offset_ns: int):
    """Front and hind legs published as separate JointState messages on one topic (two drivers),
    the hind legs' stamps ``offset_ns`` after the front legs'."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState, Header, Time = (
        ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    )
    t = np.arange(0, 2.0 + 1e-9, 0.002)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for tk in t:
            for legs, off in ((slice(0, 4), 0), (slice(4, 8), offset_ns)):
                ns = T0_NS + int(round(tk * 1e9)) + off
                q = q_true(np.array([(ns - T0_NS) * 1e-9]))[0, legs]
                msg = JointState(
                    header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                    name=list(SOLO8[legs]),
                    position=q,
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
                w.write(conn, ns, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


@pytest.mark.parametrize("offset_ns, tol", [(0, 1e-12), (1_000_000, 2e-5)])
def test_messages_carrying_joint_subsets_are_merged(tmp_path, offset_ns, tol):
    _split_publisher_bag(tmp_path / "bag", offset_ns)
    clip = load_clip(convert_log(tmp_path / "bag", tmp_path / "c.mcap", ConvertOptions(processing=NO_TRIM)).written[0])
    t = clip.meta["source"]["time_range_s"][0] + clip.t_s
    assert np.abs(clip.q - q_true(t)).max() < tol  # 1 ms apart: linear interpolation at 500 Hz, error ~1e-5 rad
    steps = _steps(clip)
    if offset_ns == 0:
        assert steps["dedupe"]["dropped"] == 1001 and steps["partial_messages"]["filled"] == {}
    else:
        assert set(steps["partial_messages"]["filled"]) == set(SOLO8)


def test_imu_fast_path_equals_message_by_message_decode(bags):
    from dataset_tools.clips import cdr
    from dataset_tools.logs.rosbag import _fast_imu, _messages, _open

    root, _ = bags
    f = _open(root / "mcap" / "mcap.mcap")
    stamps, quats = _fast_imu(f, "/imu/data")
    slow = [cdr.decode_imu_orientation(data) for _, data in _messages(f, "/imu/data")]
    assert stamps.tolist() == [s[0] for s in slow] and stamps.size == 601
    assert np.array_equal(quats, np.array([s[1] for s in slow]))


def test_base_orientation_from_tf(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    t = np.arange(0, 2.0 + 1e-9, 0.002)
    q = q_true(t)
    quat = quat_true(t)
    with Writer(tmp_path / "tf", version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        cj = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        ct = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        for k, tk in enumerate(t):
            ns = T0_NS + int(round(tk * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            head = T["std_msgs/msg/Header"](stamp=stamp, frame_id="")
            js = T["sensor_msgs/msg/JointState"](
                header=head, name=list(SOLO8), position=q[k], velocity=np.zeros(0), effort=np.zeros(0)
            )
            w.write(cj, ns, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            x, y, z, qw = quat[k]

            def tr(child, rot, stamp=stamp):
                return T["geometry_msgs/msg/TransformStamped"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom"),
                    child_frame_id=child,
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.3),
                        rotation=T["geometry_msgs/msg/Quaternion"](x=rot[0], y=rot[1], z=rot[2], w=rot[3]),
                    ),
                )

            msg = T["tf2_msgs/msg/TFMessage"](
                transforms=[tr("camera", (0.0, 0.0, 0.0, 1.0)), tr("base_link", (x, y, z, qw))]
            )
            w.write(ct, ns, ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
    clip = load_clip(convert_log(tmp_path / "tf", tmp_path / "c.mcap", ConvertOptions(processing=NO_TRIM)).written[0])
    rmse, qerr = _truth_error(clip)
    assert rmse < 1e-6 and qerr < 1e-9
    assert _steps(clip)["base_orientation"]["source"] == "/tf (tf2_msgs/msg/TFMessage, child base_link)"
