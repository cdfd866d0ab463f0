"""Joint mapping: source joint names -> robot joints, with sign, offset and units.

A mapping file (TOML)::

    robot = "solo8"            # optional: the robot it is for
    units = "deg"              # default units of the source values: "rad" or "deg" (default "rad")

    [joints]                   # one entry per robot joint
    FL_HFE = { source = "motor0", sign = -1, offset = 12.5 }
    FL_KFE = { source = "motor1", units = "rad" }
    FR_HFE = "motor2"          # just the source name: sign +1, offset 0

For each robot joint: ``q [rad] = sign * source * k + offset * k``, with k = pi/180 for degrees
and 1 for radians; ``offset`` is in the joint's units (an encoder calibration: the value to add
so that the robot's zero pose reads 0). Without a mapping file the source names must be the
robot's joint names and the values are taken in the log's units (rad for ROS JointState).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog

UNIT_SCALE = {"rad": 1.0, "deg": math.pi / 180.0}


@dataclass(frozen=True)
class JointMap:
    robot_joint: str
    source: str
    sign: float = 1.0  # +1 or -1
    offset: float = 0.0  # in ``units``
    units: str = "rad"


@dataclass(frozen=True)
class JointMapping:
    joints: tuple[JointMap, ...]  # robot order
    robot: str | None = None
    file: str | None = None  # file name, for provenance
    sha256: str | None = None

    def describe(self) -> dict:
        return {
            "file": self.file,
            "sha256": self.sha256,
            "joints": {
                j.robot_joint: {"source": j.source, "sign": j.sign, "offset": j.offset, "units": j.units}
                for j in self.joints
            },
        }


def identity_mapping(robot_names, units: str = "rad") -> JointMapping:
    return JointMapping(tuple(JointMap(n, n, 1.0, 0.0, units) for n in robot_names))


def load_mapping(path: str | Path, robot_names) -> JointMapping:
    """Read a mapping file for a robot whose joints are ``robot_names`` (robot order)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        doc = tomllib.loads(raw.decode())
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the mapping file ({exc})", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"mapping file is not valid TOML ({exc})", path) from None
    default_units = doc.get("units", "rad")
    if default_units not in UNIT_SCALE:
        raise InputError(f"units = {default_units!r}: expected 'rad' or 'deg'", path)
    joints = doc.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise InputError("mapping file has no [joints] table", path)
    unknown = [k for k in joints if k not in robot_names]
    missing = [n for n in robot_names if n not in joints]
    if unknown or missing:
        parts = []
        if missing:
            parts.append(f"robot joints without a mapping: {', '.join(missing)}")
        if unknown:
            parts.append(f"not joints of the robot: {', '.join(unknown)} (robot joints: {', '.join(robot_names)})")
        raise InputError("mapping does not match the robot: " + "; ".join(parts), path)
    out, sources = [], {}
    for name in robot_names:
        entry = joints[name]
        if isinstance(entry, str):
            entry = {"source": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("source"), str):
            raise InputError(f"joints.{name}: needs a source name (a string, or a table with source = ...)", path)
        extra = set(entry) - {"source", "sign", "offset", "units"}
        if extra:
            raise InputError(
                f"joints.{name}: unknown keys {', '.join(sorted(extra))} (source, sign, offset, units)", path
            )
        sign = entry.get("sign", 1)
        if sign not in (1, -1):
            raise InputError(f"joints.{name}: sign must be 1 or -1, got {sign!r}", path)
        offset = entry.get("offset", 0.0)
        if not isinstance(offset, int | float) or isinstance(offset, bool) or not math.isfinite(offset):
            raise InputError(f"joints.{name}: offset must be a finite number, got {offset!r}", path)
        units = entry.get("units", default_units)
        if units not in UNIT_SCALE:
            raise InputError(f"joints.{name}: units = {units!r}: expected 'rad' or 'deg'", path)
        if entry["source"] in sources:
            raise InputError(
                f"source joint '{entry['source']}' is mapped twice ({sources[entry['source']]}, {name})", path
            )
        sources[entry["source"]] = name
        out.append(JointMap(name, entry["source"], float(sign), float(offset), units))
    robot = doc.get("robot")
    return JointMapping(tuple(out), str(robot) if robot else None, path.name, hashlib.sha256(raw).hexdigest())


def apply_mapping(log: JointLog, mapping: JointMapping) -> JointLog:
    """The log in robot joints (mapping order) and rad. Refuses a log that does not carry every
    mapped source joint, naming the missing and the unknown (unmapped) source names."""
    pos = {n: i for i, n in enumerate(log.names)}
    missing = [
        f"{j.source} (-> {j.robot_joint})" if j.source != j.robot_joint else j.source
        for j in mapping.joints
        if j.source not in pos
    ]
    if missing:
        wanted = {j.source for j in mapping.joints}
        unknown = [n for n in log.names if n not in wanted]
        how = f"mapping {mapping.file}" if mapping.file else "the robot's joint names (no mapping file)"
        raise InputError(
            f"log joints do not cover the robot's joints ({how}): missing {', '.join(missing)}; "
            f"unknown log names: {', '.join(unknown) or 'none'}",
            log.path,
        )
    cols = np.array([pos[j.source] for j in mapping.joints])
    scale = np.array([UNIT_SCALE[j.units] for j in mapping.joints])
    sign = np.array([j.sign for j in mapping.joints])
    offset = np.array([j.offset for j in mapping.joints]) * scale
    q = log.position[:, cols] * (sign * scale) + offset
    ignored = [n for n in log.names if n not in {j.source for j in mapping.joints}]
    details = dict(log.details)
    if ignored:
        details["ignored_log_joints"] = ignored
    return JointLog(
        log.path,
        log.format,
        log.t_ns,
        [j.robot_joint for j in mapping.joints],
        q,
        units="rad",
        base_t_ns=log.base_t_ns,
        base_quat_xyzw=log.base_quat_xyzw,
        base_source=log.base_source,
        details=details,
        notes=list(log.notes),
    )
