"""Live capture: UDP samples (``udp`` protocol) -> raw-log MCAP (``raw_mcap.RawLogWriter``)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dataset_tools.files import InputError
from dataset_tools.logs.raw_mcap import RawLogWriter
from dataset_tools.logs.udp import MAX_DATAGRAM, decode_datagram


@dataclass
class RecordStats:
    frames: int = 0  # samples written
    drops: int = 0  # samples missing by sequence number
    reordered: int = 0  # samples whose seq was not above the last one (written; convert sorts them)
    bad: int = 0  # lines that were not valid samples
    elapsed_s: float = 0.0
    rate_hz: float = 0.0  # over the last status interval

    def line(self) -> str:
        return (
            f"record: {self.rate_hz:7.1f} Hz  {self.frames} frames  {self.drops} drops  "
            f"{self.bad} bad  {self.elapsed_s:6.1f} s"
        )


def record(
    out: str | Path,
    host: str,
    port: int,
    *,
    duration_s: float | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    status: Callable[[RecordStats], None] | None = None,
    status_every_s: float = 0.5,
    flush_s: float = 0.25,
    on_ready: Callable[[tuple[str, int]], None] | None = None,
) -> RecordStats:
    """Listen on host:port until ``duration_s`` passes, ``should_stop()`` says so or Ctrl-C;
    write every valid sample. The file is closed cleanly in every one of those cases; a SIGKILL
    loses at most the last ``flush_s`` of samples (each flush closes an MCAP chunk)."""
    out = Path(out)
    if out.exists():
        raise InputError("output exists: record does not overwrite a recording", out)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise InputError(f"cannot listen on udp://{host}:{port} ({exc.strerror})") from None
    sock.settimeout(0.05)
    stats = RecordStats()
    last_seq: int | None = None
    start = time.monotonic()
    next_status = start + status_every_s
    frames_at_status, time_at_status = 0, start
    writer = RawLogWriter(out, source=f"udp://{host}:{port}", flush_s=flush_s)

    def take(data: bytes) -> None:
        nonlocal last_seq
        recv_ns = time.time_ns()
        samples, bad = decode_datagram(data)
        stats.bad += bad
        for s in samples:
            if last_seq is not None:
                if s.seq > last_seq + 1:
                    stats.drops += s.seq - last_seq - 1
                elif s.seq <= last_seq:
                    stats.reordered += 1
            last_seq = s.seq if last_seq is None else max(last_seq, s.seq)
            writer.add(
                s.t_ns, s.name, s.position, quat_xyzw=s.quat_xyzw, velocity=s.velocity or (), log_time_ns=recv_ns
            )
            stats.frames += 1

    try:
        if on_ready is not None:
            on_ready(sock.getsockname())
        while True:
            now = time.monotonic()
            if (duration_s is not None and now - start >= duration_s) or should_stop():
                _drain(sock, take)
                break
            try:
                data, _ = sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                data = None
            if data:
                take(data)
            now = time.monotonic()
            writer.flush_if_due(now)
            if now >= next_status:
                stats.elapsed_s = now - start
                stats.rate_hz = (stats.frames - frames_at_status) / max(now - time_at_status, 1e-9)
                frames_at_status, time_at_status = stats.frames, now
                next_status = now + status_every_s
                if status is not None:
                    status(stats)
    except KeyboardInterrupt:
        pass
    finally:
        writer.close()
        sock.close()
        stats.elapsed_s = time.monotonic() - start
    return stats


def _drain(sock: socket.socket, take: Callable[[bytes], None], limit: int = 100_000) -> None:
    """Write what already waits in the socket's buffer (it arrived before the stop)."""
    sock.setblocking(False)
    for _ in range(limit):
        try:
            data, _ = sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return
        take(data)
