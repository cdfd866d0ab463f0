"""Replay a log in real time as the UDP protocol: the dry run for ``record``."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog
from dataset_tools.logs.udp import Sample, encode_sample


def replay_samples(log: JointLog) -> list[Sample]:
    """The log's samples in stamp order (stable), each with the joints it carries (finite values)
    and the base orientation at its stamp when the log has one (slerp between IMU samples)."""
    from dataset_tools.logs.processing import continuous_quats, slerp

    order = np.argsort(log.t_ns, kind="stable")
    t = log.t_ns[order]
    pos = log.position[order]
    if t.size and (t[0] < 0 or t[-1] >= 2**31 * 10**9):
        raise InputError("stamps lie outside ROS time [0, 2^31 s)", log.path)
    quat = None
    if log.base_t_ns is not None and log.base_t_ns.size:
        bo = np.argsort(log.base_t_ns, kind="stable")
        if np.array_equal(log.base_t_ns[bo], t):
            quat = log.base_quat_xyzw[bo]
        else:
            bt = log.base_t_ns[bo]
            quat, _ = slerp(
                (bt - bt[0]).astype(float), continuous_quats(log.base_quat_xyzw[bo]), (t - bt[0]).astype(float)
            )
    names = list(log.names)
    finite = np.isfinite(pos)
    out = []
    for i in range(t.size):
        ok = finite[i]
        if not ok.any():
            continue
        row = pos[i]
        if ok.all():
            nm, vals = names, row.tolist()
        else:
            nm, vals = [n for n, k in zip(names, ok, strict=True) if k], row[ok].tolist()
        out.append(Sample(len(out), int(t[i]), nm, vals, None if quat is None else quat[i].tolist()))
    return out


def replay(
    log: JointLog,
    host: str,
    port: int,
    *,
    rate: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Send the log's samples to host:port at their recorded pace times ``rate`` (one datagram
    per sample); returns the number sent."""
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"--rate must be positive, got {rate}")
    samples = replay_samples(log)
    if not samples:
        raise InputError("log has no samples to replay", log.path)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        t0 = samples[0].t_ns
        start = time.monotonic()
        for k, s in enumerate(samples):
            due = start + (s.t_ns - t0) * 1e-9 / rate
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            try:
                sock.sendto(encode_sample(s), (host, port))
            except OSError as exc:
                raise InputError(f"cannot send to udp://{host}:{port} ({exc.strerror})") from None
            if progress is not None:
                progress(k + 1, len(samples))
    finally:
        sock.close()
    return len(samples)
