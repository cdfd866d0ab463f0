"""Clip validation: small checks over a decoded clip file, each returning findings.

A finding has a stable id (``group.problem``), a severity (``error`` or ``warning``), the first
offending frame and its time when there is one, and a one-line message. A file whose messages
cannot be read at all (not MCAP, truncated, corrupt chunk) is *unusable*: its container finding
is reported and the data checks are skipped.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from dataset_tools.clips import mcap_io
from dataset_tools.clips.mcap_scan import scan

ERROR = "error"
WARNING = "warning"


@dataclass(frozen=True)
class ValidationConfig:
    """Thresholds of the checks, each with its source."""

    fps_tolerance: float = 0.01  # relative; a clip's nominal fps and its median frame step agree to 1 %
    gap_factor: float = 1.5  # a step longer than 1.5 nominal steps is a gap (a dropped frame gives 2.0)
    jitter_factor: float = 0.5  # a step shorter than half a nominal step is timing jitter
    speed_warn: float = 20.0  # rad/s; shared notes DOMAIN.md section 6 ("joint speed warn > 20 rad/s")
    max_step: float = np.pi / 2  # rad per frame: no gait moves a joint a quarter turn between two frames
    wrap_tolerance: float = 0.5  # rad: a step within 0.5 rad of a multiple of 2 pi is an encoder wrap
    quat_norm_tolerance: float = 1e-3  # | |q| - 1 |; converters write unit quaternions to float precision
    max_base_step: float = 0.5  # rad per frame of base rotation (~29 deg); larger is a tracking glitch
    frozen_s: float = 1.0  # s of bit-identical joint values: a stuck sensor or a held keyframe
    min_frames: int = 2  # a clip needs at least one transition (AMP uses (s, s') pairs)
    min_duration_s: float = 1.0  # s; AMP samples transitions across a clip; shorter clips carry little motion


@dataclass(frozen=True)
class Finding:
    id: str
    severity: str
    message: str
    frame: int | None = None
    time_s: float | None = None


@dataclass
class Report:
    path: Path
    findings: list[Finding] = field(default_factory=list)
    usable: bool = True
    robot: str | None = None
    frames: int | None = None
    duration_s: float | None = None
    reader: str | None = None

    def count(self, severity: str) -> int:
        return sum(f.severity == severity for f in self.findings)

    @property
    def status(self) -> str:
        if not self.usable:
            return "unusable"
        if self.count(ERROR):
            return "errors"
        return "warnings" if self.count(WARNING) else "clean"

    def strict(self) -> Report:
        """The same report with every warning raised to an error (``--strict``)."""
        return replace(self, findings=[replace(f, severity=ERROR) for f in self.findings])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["path"] = str(self.path)
        d["status"] = self.status
        return d


@dataclass
class _Ctx:
    """What the data checks look at: the decoded file plus arrays in robot joint order."""

    cf: mcap_io.ClipFile
    cfg: ValidationConfig
    spec: object | None = None  # robots.RobotSpec of the clip's robot, when known
    names: tuple[str, ...] = ()
    q: np.ndarray | None = None  # (T, n) rad, robot order; NaN columns for joints the file lacks
    present: np.ndarray | None = None  # (n,) bool, joints the file carries
    t_ns: np.ndarray | None = None  # (T,) header stamps
    fps: float | None = None  # nominal, from the metadata record
    bad_step: np.ndarray | None = None  # (T-1, n) bool, steps already reported as wrap or jump

    def t_s(self, frame: int) -> float | None:
        if self.t_ns is None or frame is None or not 0 <= frame < self.t_ns.size:
            return None
        return float(self.t_ns[frame] - self.t_ns[0]) * 1e-9

    def at(self, id: str, severity: str, message: str, frame: int | None = None) -> Finding:
        return Finding(id, severity, message, None if frame is None else int(frame), self.t_s(frame))


Check = Callable[[_Ctx], Iterable[Finding]]


# ---------------------------------------------------------------- file-level checks


def check_profile(ctx: _Ctx) -> Iterable[Finding]:
    header = ctx.cf.scan.header
    profile = header.profile if header else None
    if profile != "ros2":
        yield ctx.at(
            "profile.not_ros2", ERROR, f"MCAP profile is {profile!r}, not 'ros2': ROS 2 tools will not play it"
        )


def check_encodings(ctx: _Ctx) -> Iterable[Finding]:
    s = ctx.cf.scan
    for ch in s.channels.values():
        if ch.message_encoding != "cdr":
            yield ctx.at(
                "encoding.message", ERROR, f"channel {ch.topic} has message encoding '{ch.message_encoding}', not cdr"
            )
        sch = s.schema_of(ch)
        if sch is None:
            yield ctx.at("encoding.schema", ERROR, f"channel {ch.topic} has no schema")
        elif sch.encoding != "ros2msg":
            yield ctx.at(
                "encoding.schema",
                ERROR,
                f"channel {ch.topic} schema '{sch.name}' is encoded '{sch.encoding}', not ros2msg",
            )


def check_schemas(ctx: _Ctx) -> Iterable[Finding]:
    """Every ros2msg schema parses with mcap_ros2's parser (what Foxglove-style decoders do)."""
    import contextlib
    import io

    from mcap_ros2.decoder import DecoderFactory

    ours = {mcap_io.TOPIC_JOINT_STATES, mcap_io.TOPIC_TF, mcap_io.TOPIC_ROBOT_DESCRIPTION}
    s = ctx.cf.scan
    for ch in s.channels.values():
        sch = s.schema_of(ch)
        if sch is None or sch.encoding != "ros2msg":
            continue
        try:
            sink = io.StringIO()  # the vendored parser prints its failures
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                DecoderFactory().decoder_for("cdr", sch)
        except Exception as exc:  # the vendored rosidl parser raises its own exception types
            sev = ERROR if ch.topic in ours else WARNING
            yield ctx.at(
                "encoding.schema_unparsable",
                sev,
                f"{ch.topic}: schema '{sch.name}' does not parse ({type(exc).__name__}: {str(exc)[:80]})",
            )


def check_topics(ctx: _Ctx) -> Iterable[Finding]:
    s = ctx.cf.scan
    wanted = (
        (mcap_io.TOPIC_JOINT_STATES, mcap_io.JOINT_STATE_TYPES),
        (mcap_io.TOPIC_TF, mcap_io.TF_TYPES),
        (mcap_io.TOPIC_ROBOT_DESCRIPTION, mcap_io.STRING_TYPES),
    )
    for topic, types in wanted:
        chans = s.topic_channels(topic)
        if not chans:
            yield ctx.at("topics.missing", ERROR, f"no {topic} topic ({types[0]})")
            continue
        for ch in chans:
            sch = s.schema_of(ch)
            if sch is not None and sch.name not in types:
                yield ctx.at("topics.wrong_type", ERROR, f"{topic} carries {sch.name}, expected {types[0]}")
            qos = ch.metadata.get("offered_qos_profiles")
            if not qos:
                yield ctx.at(
                    "topics.qos_missing", WARNING, f"{topic} has no offered_qos_profiles metadata (ROS 2 profile)"
                )
            elif (
                topic == mcap_io.TOPIC_ROBOT_DESCRIPTION and "durability: 1" not in qos and "transient_local" not in qos
            ):
                yield ctx.at(
                    "topics.qos_durability",
                    WARNING,
                    f"{topic} is not offered transient-local: late subscribers miss the URDF",
                )
    for topic, problem in ctx.cf.decode_problems:
        yield ctx.at("topics.undecodable", ERROR, f"{topic}: {problem}")
    if ctx.cf.robot_description is None and s.topic_channels(mcap_io.TOPIC_ROBOT_DESCRIPTION):
        yield ctx.at("topics.empty", ERROR, f"{mcap_io.TOPIC_ROBOT_DESCRIPTION} has no message")


def check_metadata(ctx: _Ctx) -> Iterable[Finding]:
    rec = ctx.cf.record
    if rec is None:
        yield ctx.at("meta.missing", ERROR, f"no '{mcap_io.METADATA_NAME}' metadata record: not an smsl clip")
        return
    for key in ("schema_version", "robot", "joint_names", "fps", "frame_count", "quaternion_order", "urdf_sha256"):
        if key not in rec:
            yield ctx.at("meta.malformed", ERROR, f"metadata record lacks '{key}'")
    try:
        version = int(rec.get("schema_version", "1"))
        if not 1 <= version <= mcap_io.SCHEMA_VERSION:
            yield ctx.at(
                "meta.schema_version", ERROR, f"schema version {version} is not supported (1..{mcap_io.SCHEMA_VERSION})"
            )
    except ValueError:
        yield ctx.at("meta.malformed", ERROR, f"schema_version {rec['schema_version']!r} is not an integer")
    if rec.get("quaternion_order", mcap_io.QUATERNION_ORDER) != mcap_io.QUATERNION_ORDER:
        yield ctx.at("meta.quaternion_order", ERROR, f"quaternion order '{rec['quaternion_order']}' is not xyzw")
    js = ctx.cf.joint_states
    if "fps" in rec and ctx.fps is None:
        yield ctx.at("meta.fps", ERROR, f"fps {rec['fps']!r} is not a positive number")
    if js is not None:
        if "frame_count" in rec and rec["frame_count"] != str(js.t_ns.size):
            yield ctx.at(
                "meta.frame_count",
                ERROR,
                f"metadata says {rec['frame_count']} frames, {mcap_io.TOPIC_JOINT_STATES} has {js.t_ns.size}",
            )
        try:
            names = tuple(json.loads(rec.get("joint_names", "[]")))
        except (ValueError, TypeError):
            names = None
            yield ctx.at("meta.malformed", ERROR, "joint_names is not a JSON list")
        if names is not None and "joint_names" in rec and names != js.names:
            yield ctx.at(
                "meta.joint_names",
                ERROR,
                f"metadata joint names {list(names)} differ from {mcap_io.TOPIC_JOINT_STATES}'s {list(js.names)}",
            )
        if js.t_ns.size:
            for key, value in (("start_time_ns", js.t_ns[0]), ("end_time_ns", js.t_ns[-1])):
                if key in rec and rec[key] != str(int(value)):
                    yield ctx.at(
                        "meta.time_range", ERROR, f"metadata {key} {rec[key]} differs from the data's {int(value)}"
                    )
    try:
        meta = mcap_io.record_meta(rec)
    except ValueError as exc:
        yield ctx.at("meta.malformed", ERROR, f"provenance entries are not valid JSON ({exc})")
        return
    missing = [k for k in ("licence", "converter", "source") if k not in meta]
    if missing:
        yield ctx.at(
            "meta.provenance", WARNING, f"no {', '.join(missing)} in the metadata: the clip's origin is unknown"
        )
    src = meta.get("source")
    if isinstance(src, dict):
        lacking = [k for k in ("format", "file", "sha256") if not src.get(k)]
        if lacking:
            yield ctx.at("meta.provenance", WARNING, f"source provenance lacks {', '.join(lacking)}")
        if "/" in str(src.get("file", "")) or "\\" in str(src.get("file", "")):
            yield ctx.at("meta.source_path", WARNING, "source file name contains directories (leaks a local path)")


def check_robot(ctx: _Ctx) -> Iterable[Finding]:
    rec = ctx.cf.record or {}
    if "robot" in rec and ctx.spec is None:
        import robots

        yield ctx.at(
            "meta.robot_unknown",
            ERROR,
            f"robot '{rec['robot']}' is not described in robots/ (known: {', '.join(robots.available())})",
        )


def check_urdf(ctx: _Ctx) -> Iterable[Finding]:
    rec = ctx.cf.record or {}
    want = rec.get("urdf_sha256")
    atts = [a for a in ctx.cf.scan.attachments if a.name.endswith(".urdf")]
    if not atts:
        yield ctx.at("urdf.missing", WARNING, "no URDF attachment")
    elif want and hashlib.sha256(atts[0].data).hexdigest() != want:
        yield ctx.at(
            "urdf.hash_mismatch", ERROR, f"URDF attachment '{atts[0].name}' does not match the metadata urdf_sha256"
        )
    desc = ctx.cf.robot_description
    if want and desc is not None and hashlib.sha256(desc.encode()).hexdigest() != want:
        yield ctx.at(
            "urdf.description_mismatch",
            ERROR,
            f"{mcap_io.TOPIC_ROBOT_DESCRIPTION} does not match the metadata urdf_sha256",
        )
    if want and ctx.spec is not None and ctx.spec.urdf_sha256 != want:
        yield ctx.at(
            "urdf.robot_changed",
            WARNING,
            f"clip was made with another URDF than robots/{ctx.spec.name}'s current one (sha256 differs)",
        )


# ---------------------------------------------------------------- data checks


def check_joint_names(ctx: _Ctx) -> Iterable[Finding]:
    js = ctx.cf.joint_states
    if js.names_vary:
        yield ctx.at("joints.names_vary", ERROR, "joint names change between messages", js.first_name_change)
    if ctx.spec is None:
        return
    robot = ctx.spec.joint_names
    match = mcap_io.match_joint_names(js.names, robot)
    if len(js.names) != len(robot) or match.missing or match.extra:
        yield ctx.at(
            "joints.count",
            ERROR,
            f"{mcap_io.TOPIC_JOINT_STATES} has {len(js.names)} joint names, {ctx.spec.name} has {len(robot)}: {match.describe()}",
        )
    elif tuple(js.names) != robot:
        yield ctx.at(
            "joints.order", ERROR, f"joint names are not in {ctx.spec.name}'s order {list(robot)}: got {list(js.names)}"
        )


def check_length(ctx: _Ctx) -> Iterable[Finding]:
    T = ctx.t_ns.size
    if T < ctx.cfg.min_frames:
        yield ctx.at("clip.too_short", ERROR, f"{T} frames; a clip needs at least {ctx.cfg.min_frames}")
    elif T and (ctx.t_ns[-1] - ctx.t_ns[0]) * 1e-9 < ctx.cfg.min_duration_s:
        yield ctx.at(
            "clip.short",
            WARNING,
            f"clip lasts {(ctx.t_ns[-1] - ctx.t_ns[0]) * 1e-9:.3f} s, under {ctx.cfg.min_duration_s} s",
        )


def check_time(ctx: _Ctx) -> Iterable[Finding]:
    js, t = ctx.cf.joint_states, ctx.t_ns
    diff = np.diff(t)
    mism = np.flatnonzero(js.log_time_ns != t)
    if mism.size:
        yield ctx.at(
            "time.stamp_mismatch",
            WARNING,
            f"header stamp differs from the MCAP log time in {mism.size} messages",
            mism[0],
        )
    dup = np.flatnonzero(diff == 0)
    if dup.size:
        yield ctx.at(
            "time.duplicate",
            ERROR,
            f"{dup.size} duplicate timestamps (frame repeats the previous one's time)",
            dup[0] + 1,
        )
    back = np.flatnonzero(diff < 0)
    if back.size:
        yield ctx.at("time.not_increasing", ERROR, f"time goes backwards at {back.size} frames", back[0] + 1)
    pos = diff[diff > 0]
    if ctx.fps is None or pos.size == 0:
        return
    nominal = 1e9 / ctx.fps
    median = float(np.median(pos))
    if abs(median - nominal) > ctx.cfg.fps_tolerance * nominal:
        yield ctx.at(
            "time.fps_mismatch",
            ERROR,
            f"frames are {median * 1e-6:.3f} ms apart (median), metadata fps {ctx.fps:g} means {nominal * 1e-6:.3f} ms",
        )
        return
    gaps = np.flatnonzero(diff > ctx.cfg.gap_factor * nominal)
    if gaps.size:
        yield ctx.at(
            "time.gap",
            WARNING,
            f"{gaps.size} gaps, longest {diff.max() * 1e-9:.3f} s (nominal step {nominal * 1e-9:.4f} s)",
            gaps[0] + 1,
        )
    jit = np.flatnonzero((diff > 0) & (diff < ctx.cfg.jitter_factor * nominal))
    if jit.size:
        yield ctx.at("time.jitter", WARNING, f"{jit.size} steps shorter than half the nominal step", jit[0] + 1)


def check_base_topic(ctx: _Ctx) -> Iterable[Finding]:
    base, t = ctx.cf.base, ctx.t_ns
    if base is None:
        return
    if base.t_ns.size == 0:
        yield ctx.at("tf.missing_base", ERROR, f"{mcap_io.TOPIC_TF} has no transform to '{base.child}'")
        return
    if base.parent != mcap_io.ODOM_FRAME:
        yield ctx.at("tf.frames", WARNING, f"base transform parent is '{base.parent}', not '{mcap_io.ODOM_FRAME}'")
    if base.t_ns.shape != t.shape:
        yield ctx.at("tf.mismatch", ERROR, f"{base.t_ns.size} base transforms for {t.size} joint states")
    else:
        off = np.flatnonzero(base.t_ns != t)
        if off.size:
            yield ctx.at(
                "tf.mismatch",
                ERROR,
                f"base transform stamps differ from the joint states' in {off.size} frames",
                off[0],
            )


def _first_cell(mask: np.ndarray) -> tuple[int, int]:
    """(row, column) of the first True in a (T, n) mask, in time order."""
    r, c = np.nonzero(mask)
    k = int(np.argmin(r * mask.shape[1] + c))
    return int(r[k]), int(c[k])


def check_values(ctx: _Ctx) -> Iterable[Finding]:
    q = ctx.q[:, ctx.present]
    names = [n for n, p in zip(ctx.names, ctx.present, strict=True) if p]
    bad = ~np.isfinite(q)
    if bad.any():
        r, c = _first_cell(bad)
        kind = "NaN" if np.isnan(q[r, c]) else "Inf"
        yield ctx.at(
            "values.nonfinite",
            ERROR,
            f"{kind} in {names[c]} ({int(bad.any(axis=1).sum())} frames with non-finite values)",
            r,
        )


def check_limits(ctx: _Ctx) -> Iterable[Finding]:
    if ctx.spec is None:
        return
    lim = ctx.spec.validation_limits
    with np.errstate(invalid="ignore"):
        out = ((ctx.q < lim.lower) | (ctx.q > lim.upper)) & ctx.present
    if out.any():
        r, c = _first_cell(out)
        yield ctx.at(
            "joints.limit",
            ERROR,
            f"{ctx.names[c]} = {ctx.q[r, c]:+.3f} rad outside [{lim.lower[c]:+.2f}, {lim.upper[c]:+.2f}] "
            f"({int(out.any(axis=1).sum())} frames; validation limits from robots/{ctx.spec.name}.toml)",
            r,
        )


def check_steps(ctx: _Ctx) -> Iterable[Finding]:
    """Single-step jumps (encoder wrap-around or glitches), then joint speeds."""
    cfg = ctx.cfg
    dq = np.diff(ctx.q, axis=0)
    with np.errstate(invalid="ignore"):
        turns = np.round(dq / (2 * np.pi))
        wrap = (turns != 0) & (np.abs(dq - turns * 2 * np.pi) < cfg.wrap_tolerance)
        jump = (np.abs(dq) > cfg.max_step) & ~wrap
    ctx.bad_step = wrap | jump
    if wrap.any():
        r, c = _first_cell(wrap)
        yield ctx.at(
            "joints.wrap",
            ERROR,
            f"{ctx.names[c]} jumps {dq[r, c]:+.3f} rad in one frame: encoder wrap-around (unwrap it, e.g. numpy.unwrap) ({int(wrap.sum())} steps)",
            r + 1,
        )
    if jump.any():
        r, c = _first_cell(jump)
        yield ctx.at(
            "joints.jump",
            ERROR,
            f"{ctx.names[c]} jumps {dq[r, c]:+.3f} rad in one frame (> {cfg.max_step:.2f} rad) ({int(jump.sum())} steps)",
            r + 1,
        )
    dt = np.diff(ctx.t_ns) * 1e-9
    ok = dt > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(ok[:, None] & ~ctx.bad_step, np.abs(dq) / np.where(ok, dt, 1.0)[:, None], 0.0)
    speed = np.nan_to_num(speed, nan=0.0)
    hard = ctx.spec.velocity_limit if ctx.spec is not None else None
    if hard is not None and (speed > hard).any():
        r, c = _first_cell(speed > hard)
        yield ctx.at(
            "joints.velocity_limit",
            ERROR,
            f"{ctx.names[c]} moves at {speed[r, c]:.1f} rad/s, over the robot's {hard:g} rad/s",
            r + 1,
        )
    elif (speed > cfg.speed_warn).any():
        r, c = _first_cell(speed > cfg.speed_warn)
        yield ctx.at(
            "joints.velocity_high",
            WARNING,
            f"{ctx.names[c]} moves at {speed[r, c]:.1f} rad/s (> {cfg.speed_warn:g} rad/s) in {int((speed > cfg.speed_warn).any(axis=1).sum())} steps",
            r + 1,
        )


def check_frozen(ctx: _Ctx) -> Iterable[Finding]:
    if ctx.fps is None or ctx.q.shape[0] < 3:
        return
    need = max(2, int(np.ceil(ctx.cfg.frozen_s * ctx.fps)))  # identical steps in a row
    same = np.diff(ctx.q, axis=0) == 0
    best = None  # (first frame, joint, run length)
    for j in np.flatnonzero(ctx.present):
        padded = np.concatenate([[0], same[:, j].astype(np.int8), [0]])
        edges = np.diff(padded)
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        long = np.flatnonzero(ends - starts >= need)
        if long.size and (best is None or starts[long[0]] < best[0]):
            best = (int(starts[long[0]]), int(j), int(ends[long[0]] - starts[long[0]]))
    if best is not None:
        f, j, n = best
        yield ctx.at(
            "values.frozen",
            WARNING,
            f"{ctx.names[j]} holds exactly the same value for {n + 1} frames ({n / ctx.fps:.2f} s): stuck sensor or held pose",
            f,
        )


def check_quaternion(ctx: _Ctx) -> Iterable[Finding]:
    base = ctx.cf.base
    if base is None or base.quat_xyzw.shape[0] == 0:
        return
    quat = base.quat_xyzw
    finite = np.isfinite(quat).all(axis=1)
    if not finite.all():
        yield ctx.at(
            "base.nonfinite",
            ERROR,
            f"base quaternion not finite in {int((~finite).sum())} frames",
            np.flatnonzero(~finite)[0],
        )
    norm = np.linalg.norm(np.where(finite[:, None], quat, 0.0), axis=1)
    off = np.flatnonzero(finite & (np.abs(norm - 1.0) > ctx.cfg.quat_norm_tolerance))
    if off.size:
        yield ctx.at(
            "base.quat_norm", ERROR, f"base quaternion norm {norm[off[0]]:.4f} is not 1 ({off.size} frames)", off[0]
        )
    unit = np.where(norm[:, None] > 0, quat / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
    dot = np.einsum("ij,ij->i", unit[1:], unit[:-1])
    valid = finite[1:] & finite[:-1] & (norm[1:] > 0) & (norm[:-1] > 0)
    flips = np.flatnonzero(valid & (dot < 0))
    if flips.size:
        yield ctx.at(
            "base.quat_sign_flip",
            WARNING,
            f"base quaternion changes sign ({flips.size} frames): same rotation, but breaks interpolation and finite differences",
            flips[0] + 1,
        )
    angle = 2 * np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    big = np.flatnonzero(valid & (angle > ctx.cfg.max_base_step))
    if big.size:
        yield ctx.at(
            "base.rotation_jump",
            WARNING,
            f"base turns {np.degrees(angle[big[0]]):.1f} deg in one frame ({big.size} steps)",
            big[0] + 1,
        )


FILE_CHECKS: tuple[Check, ...] = (
    check_profile,
    check_encodings,
    check_schemas,
    check_topics,
    check_metadata,
    check_robot,
    check_urdf,
)
DATA_CHECKS: tuple[Check, ...] = (
    check_joint_names,
    check_length,
    check_time,
    check_base_topic,
    check_values,
    check_limits,
    check_steps,
    check_frozen,
    check_quaternion,
)


def _context(cf: mcap_io.ClipFile, cfg: ValidationConfig) -> _Ctx:
    import robots

    ctx = _Ctx(cf, cfg)
    rec = cf.record or {}
    try:
        fps = float(rec["fps"])
        ctx.fps = fps if np.isfinite(fps) and fps > 0 else None
    except (KeyError, ValueError):
        ctx.fps = None
    if "robot" in rec:
        try:
            ctx.spec = robots.load(rec["robot"])
        except robots.RobotDescriptionError:
            ctx.spec = None
    js = cf.joint_states
    if js is not None:
        ctx.t_ns = js.t_ns
        if ctx.spec is not None:
            ctx.names = ctx.spec.joint_names
            ctx.q, match = mcap_io.select_joints(js, ctx.names)
            ctx.present = match.index >= 0
        else:
            ctx.names, ctx.q = js.names, js.position
            ctx.present = np.ones(len(js.names), dtype=bool)
    return ctx


def validate_file(path: str | Path, config: ValidationConfig | None = None) -> Report:
    """All checks on one file. Never raises for a bad file: problems become findings."""
    cfg = config or ValidationConfig()
    path = Path(path)
    report = Report(path)
    s = scan(path)
    for p in s.problems:
        sev = WARNING if p.id in ("container.no_summary", "container.trailing_bytes") else ERROR
        report.findings.append(Finding(p.id, sev, p.message))
    if s.fatal:
        report.usable = False
        return report
    cf = mcap_io.read_clip_file(path, s)
    ctx = _context(cf, cfg)
    for check in FILE_CHECKS:
        report.findings.extend(check(ctx))
    js = cf.joint_states
    if js is None:
        if not any(f.id == "topics.undecodable" for f in report.findings) and s.topic_channels(
            mcap_io.TOPIC_JOINT_STATES
        ):
            report.findings.append(
                Finding("topics.wrong_type", ERROR, f"{mcap_io.TOPIC_JOINT_STATES} cannot be read as JointState (cdr)")
            )
        return report
    report.robot = ctx.spec.name if ctx.spec is not None else (cf.record or {}).get("robot")
    report.frames = int(js.t_ns.size)
    report.duration_s = float(js.t_ns[-1] - js.t_ns[0]) * 1e-9 if js.t_ns.size else 0.0
    report.reader = js.reader
    if js.t_ns.size == 0:
        report.findings.append(Finding("clip.too_short", ERROR, f"{mcap_io.TOPIC_JOINT_STATES} has no messages"))
        return report
    for check in DATA_CHECKS:
        report.findings.extend(check(ctx))
    return report


def exit_code(reports: list[Report]) -> int:
    """0 clean, 1 error findings, 2 an unusable file."""
    if any(not r.usable for r in reports):
        return 2
    return 1 if any(r.count(ERROR) for r in reports) else 0


def format_report(report: Report) -> str:
    ne, nw = report.count(ERROR), report.count(WARNING)
    parts = [f"{ne} error{'s' * (ne != 1)}, {nw} warning{'s' * (nw != 1)}"]
    if report.frames is not None:
        parts.append(
            f"{report.robot or '?'}, {report.frames} frames, {report.duration_s:.2f} s, {report.reader} reader"
        )
    lines = [f"{report.path}: {report.status} ({'; '.join(parts)})"]
    if report.findings:
        lines.append(f"  {'severity':8s}  {'id':26s}  {'frame':>7s}  {'time s':>8s}  message")
        for f in report.findings:
            frame = "" if f.frame is None else str(f.frame)
            t = "" if f.time_s is None else f"{f.time_s:.3f}"
            lines.append(f"  {f.severity:8s}  {f.id:26s}  {frame:>7s}  {t:>8s}  {f.message}")
    return "\n".join(lines)
