"""smsl-dataset validate: each defect gives its finding at the right frame, or the right exit code."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from clip_fixtures import PROVENANCE, chunk_offset, flip_byte, rewrite_mcap, trot_arrays, trot_clip
from conftest import REPO

from dataset_tools import load_clip, save_clip
from dataset_tools.cli import main
from dataset_tools.clips.mcap_io import write_clip
from dataset_tools.clips.validate import ERROR, WARNING, validate_file
from dataset_tools.files import InputError

FRAMES = 150
K = 60  # the frame the defects are put at


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "good.mcap"
    save_clip(trot_clip(FRAMES), path)
    return path


def _write(path, solo8, *, names=None, t_ns=None, q=None, quat=None, fps=50.0, meta=PROVENANCE):
    t0, q0, quat0 = trot_arrays(FRAMES)
    write_clip(
        path,
        robot="solo8",
        joint_names=names or solo8.joint_names,
        fps=fps,
        t_ns=t0 if t_ns is None else t_ns,
        q=q0 if q is None else q,
        base_quat_xyzw=quat0 if quat is None else quat,
        urdf_text=solo8.urdf_text,
        urdf_name="solo.urdf",
        meta=meta,
        skill="trot",
    )
    return path


def _ids(report):
    return {f.id: f for f in report.findings}


def _cli(*args, capsys):
    code = main(["validate", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_clean_clip_has_no_findings(good, capsys):
    report = validate_file(good)
    assert report.findings == [] and report.status == "clean" and report.reader == "fast"
    assert report.frames == FRAMES and report.robot == "solo8"
    code, out, _ = _cli(good, capsys=capsys)
    assert code == 0 and "clean" in out


def _defect(solo8, kind):
    t, q, quat = trot_arrays(FRAMES)
    j = 3  # FR_KFE
    if kind == "nan":
        q[K, j] = np.nan
    elif kind == "duplicate":
        t[K] = t[K - 1]
    elif kind == "backwards":
        t[K] = t[K - 1] - 1000
    elif kind == "sign_flip":
        quat[K:] *= -1
    elif kind == "wrap":
        q[K:, j] += 2 * np.pi  # the encoder wrapped: same angle, one turn off
    elif kind == "jump":
        q[K, j] += 2.0
    elif kind == "limit":
        q[K, 0] = solo8.validation_limits.upper[0] + 0.05  # just past the validation limit (robots/solo8.toml)
    elif kind == "gap":
        t[K:] += 200_000_000  # 10 frames missing
    elif kind == "quat_norm":
        quat[K] *= 1.1
    elif kind == "frozen":
        q[K : K + 60, j] = q[K, j]  # held for 1.2 s
    elif kind == "fast":
        q[K:, 0] += 0.5  # 0.5 rad in 20 ms = 25 rad/s
    return t, q, quat


DEFECTS = [
    # kind, finding id, severity, first frame
    ("nan", "values.nonfinite", ERROR, K),
    ("duplicate", "time.duplicate", ERROR, K),
    ("backwards", "time.not_increasing", ERROR, K),
    ("sign_flip", "base.quat_sign_flip", WARNING, K),
    ("wrap", "joints.wrap", ERROR, K),
    ("jump", "joints.jump", ERROR, K),
    ("limit", "joints.limit", ERROR, K),
    ("gap", "time.gap", WARNING, K),
    ("quat_norm", "base.quat_norm", ERROR, K),
    ("frozen", "values.frozen", WARNING, K),
    ("fast", "joints.velocity_high", WARNING, K),
]


@pytest.mark.parametrize("kind, fid, severity, frame", DEFECTS, ids=[d[0] for d in DEFECTS])
def test_data_defect_gives_its_finding_at_the_first_offending_frame(tmp_path, solo8, kind, fid, severity, frame):
    t, q, quat = _defect(solo8, kind)
    path = _write(tmp_path / f"{kind}.mcap", solo8, t_ns=t, q=q, quat=quat)
    found = _ids(validate_file(path))
    assert fid in found, found
    f = found[fid]
    assert f.severity == severity and f.frame == frame
    assert f.time_s == pytest.approx((t[frame] - t[0]) * 1e-9)
    if kind == "wrap":
        assert "FR_KFE" in f.message and "wrap" in f.message
        assert "joints.jump" not in found  # one cause, one finding
    if kind == "sign_flip":
        assert set(found) == {"base.quat_sign_flip"}  # nothing else is wrong with that clip


def test_seven_joint_names(tmp_path, solo8, capsys):
    t, q, quat = trot_arrays(FRAMES)
    path = _write(tmp_path / "seven.mcap", solo8, names=solo8.joint_names[:7], q=q[:, :7])
    found = _ids(validate_file(path))
    assert "has 7 joint names, solo8 has 8: missing HR_KFE" in found["joints.count"].message
    code, out, err = _cli(path, capsys=capsys)
    assert code == 1 and "joints.count" in out and err == ""
    with pytest.raises(InputError, match="seven.mcap.*HR_KFE"):
        load_clip(path)


def test_wrong_joint_order_and_fps(tmp_path, solo8):
    t, q, quat = trot_arrays(FRAMES)
    names = list(solo8.joint_names)
    names[0], names[1] = names[1], names[0]
    found = _ids(validate_file(_write(tmp_path / "order.mcap", solo8, names=names, q=q[:, [1, 0, 2, 3, 4, 5, 6, 7]])))
    assert "joints.order" in found
    found = _ids(validate_file(_write(tmp_path / "fps.mcap", solo8, fps=60.0)))
    assert "time.fps_mismatch" in found


def test_truncated_file_is_unusable(good, tmp_path, capsys):
    data = good.read_bytes()
    path = tmp_path / "truncated.mcap"
    path.write_bytes(data[: len(data) * 2 // 3])
    report = validate_file(path)
    assert not report.usable and [f.id for f in report.findings] == ["container.truncated"]
    code, out, err = _cli(path, capsys=capsys)
    assert code == 2 and "container.truncated" in out and "Traceback" not in err
    with pytest.raises(InputError, match="truncated"):
        load_clip(path)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("smsl-dataset: error: ") and str(path) in err and err.count("\n") == 1


def test_flipped_byte_in_a_chunk_is_caught_by_its_crc(good, tmp_path, capsys):
    start, length = chunk_offset(good)
    path = tmp_path / "flipped.mcap"
    flip_byte(good, path, start + length // 2)
    report = validate_file(path)
    assert not report.usable
    assert report.findings[0].id in ("container.chunk_crc", "container.chunk_corrupt")
    code, _, _ = _cli(path, capsys=capsys)
    assert code == 2
    with pytest.raises(InputError, match="flipped.mcap"):
        load_clip(path)


def test_flipped_byte_in_the_summary(good, tmp_path):
    from mcap.reader import make_reader

    with open(good, "rb") as fh:
        reader = make_reader(fh)
        stats_count = reader.get_summary().statistics.message_count
    data = good.read_bytes()
    footer = len(data) - 8 - 29  # footer record: opcode, length, 20 bytes; then the magic
    summary_start = int.from_bytes(data[footer + 9 : footer + 17], "little")
    path = tmp_path / "summary.mcap"
    # the first summary record is a schema: flip a byte of its name
    flip_byte(good, path, summary_start + 9 + 2 + 4 + 3)
    report = validate_file(path)
    assert report.usable and [f.id for f in report.findings] == ["container.summary_corrupt", "container.summary_crc"]
    assert load_clip(path).num_frames == FRAMES  # the data section is intact
    assert stats_count == 2 * FRAMES + 1


def test_wrong_profile_and_missing_topic(good, tmp_path, capsys):
    ros1 = tmp_path / "profile.mcap"
    rewrite_mcap(good, ros1, profile="ros1")
    found = _ids(validate_file(ros1))
    assert set(found) == {"profile.not_ros2"}
    no_tf = tmp_path / "no_tf.mcap"
    rewrite_mcap(good, no_tf, drop_topics=("/tf",))
    found = _ids(validate_file(no_tf))
    assert "no /tf topic" in found["topics.missing"].message
    code, _, _ = _cli(good, ros1, no_tf, capsys=capsys)
    assert code == 1
    with pytest.raises(InputError, match="no /tf topic"):
        load_clip(no_tf)
    no_js = tmp_path / "no_js.mcap"
    rewrite_mcap(good, no_js, drop_topics=("/joint_states",))
    assert "no /joint_states topic" in _ids(validate_file(no_js))["topics.missing"].message


def test_strict_json_and_exit_codes(tmp_path, solo8, good, capsys):
    t, q, quat = _defect(solo8, "sign_flip")
    warn = _write(tmp_path / "warn.mcap", solo8, t_ns=t, q=q, quat=quat)
    assert _cli(warn, capsys=capsys)[0] == 0  # warnings alone pass
    code, out, _ = _cli("--strict", "--json", warn, good, capsys=capsys)
    assert code == 1
    reports = json.loads(out)
    assert [r["status"] for r in reports] == ["errors", "clean"]
    (f,) = reports[0]["findings"]
    assert f == {
        "id": "base.quat_sign_flip",
        "severity": "error",
        "frame": K,
        "time_s": pytest.approx(K / 50),
        "message": f["message"],
    }
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    assert _cli(good, not_mcap, capsys=capsys)[0] == 2


def test_metadata_inconsistent_with_the_data(tmp_path, solo8):
    meta = {k: v for k, v in PROVENANCE.items() if k != "licence"}
    found = _ids(validate_file(_write(tmp_path / "nolicence.mcap", solo8, meta=meta)))
    assert found["meta.provenance"].severity == WARNING and "licence" in found["meta.provenance"].message
    # rewrite the record with a wrong frame count and URDF hash, through the mcap library
    from mcap.reader import make_reader
    from mcap.writer import Writer

    src = _write(tmp_path / "src.mcap", solo8)
    dst = tmp_path / "badmeta.mcap"
    with open(src, "rb") as fh, open(dst, "wb") as out:
        r = make_reader(fh)
        s = r.get_summary()
        w = Writer(out)
        w.start("ros2", "test")
        sid = {k: w.register_schema(v.name, v.encoding, v.data) for k, v in s.schemas.items()}
        cid = {
            k: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id], c.metadata)
            for k, c in s.channels.items()
        }
        for m in r.iter_metadata():
            rec = dict(m.metadata, frame_count="999", urdf_sha256="ab" * 32)
            w.add_metadata(m.name, rec)
        for a in r.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for _, c, msg in r.iter_messages(log_time_order=False):
            w.add_message(cid[c.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()
    found = _ids(validate_file(dst))
    assert {"meta.frame_count", "urdf.hash_mismatch", "urdf.description_mismatch", "urdf.robot_changed"} <= set(found)


def test_validate_cli_runs_as_a_program(good):
    proc = subprocess.run(
        [sys.executable, "-m", "dataset_tools.cli", "validate", str(good), str(good) + ".missing"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert proc.returncode == 2 and "container.unreadable" in proc.stdout and proc.stderr == ""


def test_random_damage_never_raises_anything_but_input_error(tmp_path):
    """Flip or cut bytes anywhere: validate reports, load_clip raises InputError, nothing else."""
    path = tmp_path / "small.mcap"
    save_clip(trot_clip(40), path)
    data = path.read_bytes()
    rng = np.random.default_rng(7)
    bad = tmp_path / "bad.mcap"
    seen = set()
    for k in range(120):
        d = bytearray(data)
        d[int(rng.integers(0, len(d)))] ^= int(rng.integers(1, 256))
        if k % 3 == 0:
            d = d[: int(rng.integers(0, len(d)))]
        bad.write_bytes(bytes(d))
        report = validate_file(bad)
        seen.update(f.id for f in report.findings)
        assert report.findings, "damage went unnoticed"
        try:
            load_clip(bad)
        except InputError as exc:
            assert "\n" not in str(exc) and str(bad) in str(exc)
    assert {"container.truncated", "container.data_crc"} <= seen
