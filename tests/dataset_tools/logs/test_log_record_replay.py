"""record + replay over loopback: completeness, identical values, clean close on SIGTERM, and
what a SIGKILL leaves (everything up to the last flushed chunk)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import REPO
from log_fixtures import SOLO8, q_true, quat_true

from dataset_tools import load_clip
from dataset_tools.clips.mcap_scan import scan
from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog
from dataset_tools.logs.log_to_clips import convert_log
from dataset_tools.logs.record import record
from dataset_tools.logs.replay import replay, replay_samples
from dataset_tools.logs.rosbag import read_rosbag
from dataset_tools.logs.udp import ProtocolError, Sample, decode_line, encode_sample, parse_address

T0 = 1_700_000_000 * 10**9


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log(duration_s: float, rate_hz: float = 200.0) -> JointLog:
    t = np.arange(0, duration_s + 1e-9, 1.0 / rate_hz)
    t_ns = T0 + np.round(t * 1e9).astype(np.int64)
    return JointLog("mem", "test", t_ns, SOLO8, q_true(t), units="rad", base_t_ns=t_ns, base_quat_xyzw=quat_true(t))


def _start_recorder(out, port):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "dataset_tools.cli", "record", "-o", str(out), "--source", f"udp://127.0.0.1:{port}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )
    line = proc.stderr.readline()  # "record: listening on ..." once the socket is bound (EOF if it died)
    assert "listening on udp://127.0.0.1:" in line, line + proc.stderr.read()
    return proc


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGINT])
def test_replay_at_200_hz_arrives_complete_with_identical_values_and_a_signal_closes_cleanly(tmp_path, stop):
    port = _free_port()
    out = tmp_path / "raw.mcap"
    proc = _start_recorder(out, port)
    try:
        log = _log(1.5)
        sent = replay(log, "127.0.0.1", port)
        time.sleep(0.3)
        proc.send_signal(stop)
        stdout, stderr = proc.communicate(timeout=15)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, stderr
    assert f"{sent} frames" in stdout and "0 dropped" in stdout
    s = scan(out)
    assert s.fatal is None and s.has_summary  # closed cleanly: summary and footer written
    raw = read_rosbag(out)
    assert raw.num_samples == sent == log.num_samples
    assert np.array_equal(raw.t_ns, log.t_ns)
    assert raw.names == SOLO8 and np.array_equal(raw.position, log.position)  # bit-identical
    assert np.array_equal(raw.base_quat_xyzw, log.base_quat_xyzw) and raw.base_source.startswith("/imu ")
    clip = load_clip(convert_log(out, tmp_path / "clip.mcap").written[0])
    t = clip.meta["source"]["time_range_s"][0] + clip.t_s
    assert np.sqrt(np.mean((clip.q - q_true(t)) ** 2)) < 1e-6


def test_kill_9_during_record_leaves_a_file_that_convert_reads_up_to_the_last_flushed_chunk(tmp_path):
    port = _free_port()
    out = tmp_path / "raw.mcap"
    proc = _start_recorder(out, port)
    log = _log(3.0)
    count = {"sent": 0}

    def progress(done, total):
        count["sent"] = done

    def send():
        try:
            replay(log, "127.0.0.1", port, progress=progress)
        except InputError:
            pass  # the recorder is gone

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    time.sleep(2.0)
    sent_before_kill = count["sent"]
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    sender.join(timeout=10)
    assert scan(out).fatal.id == "container.truncated"
    raw = read_rosbag(out)
    assert any("ends early" in n for n in raw.notes)
    n = raw.num_samples
    # at most the last second (200 samples) lost; a sample or two may slip in between reading the count and the kill
    assert sent_before_kill - 200 <= n <= sent_before_kill + 5
    assert np.array_equal(raw.position, log.position[:n]) and np.array_equal(raw.t_ns, log.t_ns[:n])
    result = convert_log(out, tmp_path / "clip.mcap")
    clip = load_clip(result.written[0])
    assert clip.meta["source"]["reader"]["truncated_files"] == ["raw.mcap"]
    assert clip.duration_s > 0.5


def test_record_counts_drops_and_bad_lines_and_stops_after_its_duration(tmp_path):
    port = _free_port()
    out = tmp_path / "raw.mcap"
    ready = threading.Event()
    result, lines = {}, []

    def run():
        result["stats"] = record(
            out, "127.0.0.1", port, duration_s=1.5, on_ready=lambda addr: ready.set(), status=lines.append
        )

    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(10)
    names = list(SOLO8)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for seq in (0, 1, 2, 5):  # 3 and 4 lost
            s.sendto(encode_sample(Sample(seq, T0 + seq * 10**7, names, [0.1 * seq] * 8)), ("127.0.0.1", port))
        s.sendto(b'{"v": 1, "seq": 6}\nnot json\n', ("127.0.0.1", port))  # two bad lines
        two = encode_sample(Sample(6, T0 + 6 * 10**7, names, [0.6] * 8)) + encode_sample(
            Sample(7, T0 + 7 * 10**7, names, [0.7] * 8)
        )
        s.sendto(two, ("127.0.0.1", port))  # one datagram, two samples
    th.join(timeout=10)
    st = result["stats"]
    assert (st.frames, st.drops, st.bad) == (6, 2, 2) and 1.4 < st.elapsed_s < 3.0
    assert len(lines) >= 2 and "6 frames  2 drops  2 bad" in lines[-1].line()  # the live status line
    raw = read_rosbag(out)
    assert raw.position[:, 0].tolist() == [0.0, 0.1, 0.2, 0.5, 0.6, 0.7]
    with pytest.raises(InputError, match="output exists"):
        record(out, "127.0.0.1", port, duration_s=0.1)


def test_protocol_lines_and_addresses():
    s = Sample(3, 12345, ["a", "b"], [0.1, -1e-300], [0.0, 0.0, 0.0, 1.0], [1.0, 2.0])
    assert decode_line(encode_sample(s)) == s
    for bad, why in (
        (b"[1]", "not a JSON object"),
        (b'{"v": 2, "seq": 0, "t_ns": 0, "name": ["a"], "position": [0]}', "protocol version"),
        (b'{"v": 1, "seq": 0, "t_ns": -1, "name": ["a"], "position": [0]}', "t_ns"),
        (b'{"v": 1, "seq": 0, "t_ns": 0, "name": ["a", "b"], "position": [0]}', "list of 2"),
        (b'{"v": 1, "seq": 0, "t_ns": 0, "name": ["a"], "position": [NaN]}', "finite"),
        (b'{"v": 1, "seq": 0, "t_ns": 0, "name": ["a", "a"], "position": [0, 0]}', "repeats"),
    ):
        with pytest.raises(ProtocolError, match=why):
            decode_line(bad)
    assert parse_address("udp://:9000") == ("127.0.0.1", 9000)
    assert parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("udp://10.0.0.2:9001") == ("10.0.0.2", 9001)
    assert parse_address("localhost:9002") == ("localhost", 9002)
    for bad in ("tcp://x:1", "udp://host", "udp://:70000"):
        with pytest.raises(InputError):
            parse_address(bad)


def test_replay_sends_the_joints_each_sample_carries():
    t_ns = np.array([30, 10, 20], dtype=np.int64)
    pos = np.array([[3.0, 3.5], [1.0, np.nan], [2.0, 2.5]])
    samples = replay_samples(JointLog("mem", "t", t_ns, ["a", "b"], pos))
    assert [(s.seq, s.t_ns, s.name, s.position) for s in samples] == [
        (0, 10, ["a"], [1.0]),
        (1, 20, ["a", "b"], [2.0, 2.5]),
        (2, 30, ["a", "b"], [3.0, 3.5]),
    ]
