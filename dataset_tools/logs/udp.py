"""The UDP protocol of live joint readings (``record`` listens, ``replay`` and the robot bridge send).

One datagram carries one or more lines; each line is one JSON object, UTF-8, ending in "\\n"::

    {"v": 1, "seq": 17, "t_ns": 1734000000123456789, "name": ["FL_HFE", ...], "position": [0.81, ...],
     "quat_xyzw": [0.0, 0.0, 0.0, 1.0]}

- ``v``: protocol version, 1.
- ``seq``: sample counter of the sender, +1 per sample; a jump counts as dropped samples.
- ``t_ns``: sample time in ns on the sender's clock (>= 0, < 2^31 s); becomes the header stamp.
- ``name`` / ``position``: joint names and positions (rad, or the units the mapping file says).
- ``quat_xyzw`` (optional): base orientation (IMU), x y z w.
- ``velocity`` (optional): joint velocities, same order as ``name``.
Floats are written with Python's shortest round-trip repr, so values arrive bit-identical.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from urllib.parse import urlsplit

PROTOCOL_VERSION = 1
DEFAULT_PORT = 9870
LOOPBACK = "127.0.0.1"
MAX_DATAGRAM = 65507  # UDP payload limit over IPv4


class ProtocolError(ValueError):
    """A line that is not a valid sample of the protocol."""


@dataclass
class Sample:
    seq: int
    t_ns: int
    name: list[str]
    position: list[float]
    quat_xyzw: list[float] | None = None
    velocity: list[float] | None = None


def encode_sample(s: Sample) -> bytes:
    obj = {
        "v": PROTOCOL_VERSION,
        "seq": int(s.seq),
        "t_ns": int(s.t_ns),
        "name": list(s.name),
        "position": [float(x) for x in s.position],
    }
    if s.quat_xyzw is not None:
        obj["quat_xyzw"] = [float(x) for x in s.quat_xyzw]
    if s.velocity is not None:
        obj["velocity"] = [float(x) for x in s.velocity]
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode()


def finite_floats(obj: dict, key: str, n: int) -> list[float]:
    """``obj[key]`` as n finite floats; a missing key, another length or a non-number is a ProtocolError."""
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise ProtocolError(f"'{key}' must be a list of {n} numbers")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ProtocolError(f"'{key}' holds {x!r}, not a finite number")
        out.append(float(x))
    return out


def decode_line(line: bytes | str) -> Sample:
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise ProtocolError("not a JSON object")
    if obj.get("v") != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {obj.get('v')!r}, expected {PROTOCOL_VERSION}")
    for key in ("seq", "t_ns", "name", "position"):
        if key not in obj:
            raise ProtocolError(f"missing '{key}'")
    seq, t_ns = obj["seq"], obj["t_ns"]
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise ProtocolError(f"'seq' must be a non-negative integer, got {seq!r}")
    if isinstance(t_ns, bool) or not isinstance(t_ns, int) or not 0 <= t_ns < 2**31 * 10**9:
        raise ProtocolError(f"'t_ns' must be an integer in [0, 2^31 s), got {t_ns!r}")
    names = obj["name"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise ProtocolError("'name' must be a non-empty list of joint names")
    if len(set(names)) != len(names):
        raise ProtocolError("'name' repeats a joint")
    pos = finite_floats(obj, "position", len(names))
    quat = finite_floats(obj, "quat_xyzw", 4) if obj.get("quat_xyzw") is not None else None
    vel = finite_floats(obj, "velocity", len(names)) if obj.get("velocity") is not None else None
    return Sample(seq, t_ns, names, pos, quat, vel)


def decode_datagram(data: bytes) -> tuple[list[Sample], int]:
    """The samples of one datagram and the number of lines that were not valid samples."""
    samples, bad = [], 0
    for line in data.split(b"\n"):
        if not line.strip():
            continue
        try:
            samples.append(decode_line(line))
        except ProtocolError:
            bad += 1
    return samples, bad


def parse_address(text: str, default_host: str = LOOPBACK) -> tuple[str, int]:
    """``udp://HOST:PORT``, ``HOST:PORT``, ``udp://:PORT`` or ``PORT`` -> (host, port); no host: loopback."""
    from dataset_tools.files import InputError

    t = text if "//" in text else "udp://" + text
    if t.startswith("udp://") and t[6:].isdigit():
        t = "udp://:" + t[6:]
    parts = urlsplit(t)
    if parts.scheme != "udp":
        raise InputError(f"'{text}' is not a UDP address (udp://HOST:PORT)")
    try:
        port = parts.port
    except ValueError:
        port = None
    if port is None or not 0 < port < 65536:
        raise InputError(f"'{text}' has no valid port (udp://HOST:PORT)")
    return parts.hostname or default_host, port
