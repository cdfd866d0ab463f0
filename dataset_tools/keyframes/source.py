"""Keyframe file format: a gait posed by hand in a TOML file, and its parser.

A keyframe file describes one periodic skill as a researcher would pose a robot: the timing of a
gait cycle (which foot is on the ground when), a few key poses over the cycle (each leg either as
a foot position relative to its hip or as joint angles), and the base's height and orientation.
``keyframes_to_clip`` (``build``) interpolates it smoothly and periodically (``synthesis``), solves
the legs with the analytic planar-leg IK (``dataset_tools.retarget.leg_ik``), checks the result
with Pinocchio (``checks``: stance feet on the ground, no penetration, no skate, joint limits, the
centre of mass over the support in double support) and returns a ``Clip`` whose metadata records
its provenance (file name, sha256, parameters) and the check figures.

File format (all lengths in m, joint angles in rad, base angles in degrees; example in
``motions/sources/``)::

    [clip]
    name = "trot_forward"      # clip name (meta["name"])
    robot = "solo8"            # robots.load() name
    skill = "quadruped"        # clip label (the training env's skill names: "quadruped", "biped")
    licence = "CC-BY-4.0"
    fps = 50.0                 # frame rate of the clip, Hz (the policy rate)
    cycles = 12                # gait cycles in the clip

    [gait]
    period_s = 0.6             # one gait cycle, s
    [gait.stance]              # per foot on the ground at some time: [touchdown phase, duty]
    FL = [0.0, 0.5]            # touches down at phase 0.0 and stays down for half the cycle
                               # (duty 1: the foot never lifts, e.g. a standing pose)

    [base]
    height_m = 0.23            # base origin above the ground
    roll_deg = 0.0             # ROS convention: roll about x, pitch about y (negative = nose up)
    pitch_deg = 0.0

    [[pose]]                   # a key pose; phase in [0, 1) of the cycle
    phase = 0.0
    FL = { x = 0.045, h = 0.0 }      # foot: x forward of its hip along the heading, h = height of
                                     # the foot sphere's bottom above the ground
    FR = { hfe = 0.8, kfe = -1.6 }   # or joint angles (legs that never touch the ground)
    base = { height_m = 0.235 }      # optional base keys (height_m, roll_deg, pitch_deg)

    [check]                    # optional: this file's tolerances (KeyframeCheckConfig)
    balance_margin_m = 0.04    # replaces KeyframeCheckConfig.balance_margin (reason in a comment)

Interpolation, per leg and cycle phase:
- Stance (a foot leg listed in ``[gait.stance]``): the foot is on the ground (h = 0) and moves
  along a straight line at constant speed from its touchdown key to its lift-off key (the body
  moves at constant speed over the planted foot); both keys are required, keys inside stance must
  lie on that line.
- Swing: cubic Hermite through the lift-off key, the swing keys and the next touchdown key, with
  the stance speed at both ends (the foot leaves and meets the ground at ground speed zero) and
  zero vertical speed there; inner slopes by the Fritsch-Carlson rule, so the height never dips
  below its keys (no ground penetration between keys).
- Legs without stance (foot or joint keys) and the base keys: periodic monotone cubic Hermite
  (Fritsch-Carlson) over the cycle.

The world frame is z up with the heading along +x; the base origin sits above the world origin
(clips carry no base position). Each leg's foot target lies in the leg's plane (its lateral
position follows from the leg geometry and the base roll).

Static balance (``checks.support_distance``): per frame, the distance of the whole-body centre of mass
(``pinocchio.centerOfMass`` of the full configuration) projected on the ground from the support
polygon of the stance feet (the convex hull of their contact points; two feet: the segment
between them; one foot: the point), 0 inside. In double support (two or more stance feet) it must
not exceed the balance margin; single-support frames are reported, not checked (a dynamic walk
on point feet is balanced only by its next step). The per-frame figure and its maxima are in the
clip's ``quality["balance"]``.

Output values are rounded to 1e-9 (rad; unit quaternion components) so that the same file gives
the same clip bytes on machines whose math libraries differ in the last bit.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError

FORMAT = "smsl-keyframes"
ROUND_DECIMALS = 9  # output rounding: 1e-9 rad (see the module docstring)
PHASE_EPS = 1e-9  # phases closer than this are the same phase
BASE_KEYS = ("height_m", "roll_deg", "pitch_deg")


@dataclass(frozen=True)
class LegKeys:
    kind: str  # "foot" (x, h) or "joints" (hfe, kfe)
    phases: np.ndarray  # (K,) in [0, 1), increasing
    values: np.ndarray  # (K, 2)


@dataclass(frozen=True)
class KeyframeSource:
    path: Path
    name: str
    robot: str
    skill: str
    licence: str
    fps: float
    cycles: int
    period_s: float
    stance: dict[str, tuple[float, float]]  # leg -> (touchdown phase, duty)
    legs: dict[str, LegKeys]
    base_default: dict[str, float]  # height_m, roll_deg, pitch_deg
    base_keys: dict[str, tuple[np.ndarray, np.ndarray]]  # quantity -> (phases, values)
    balance_margin: float | None = None  # m, the file's [check] balance_margin_m (None: the config's)

    @property
    def frames_per_cycle(self) -> float:
        return self.period_s * self.fps

    @property
    def num_frames(self) -> int:
        return int(round(self.cycles * self.frames_per_cycle))


# ---------------------------------------------------------------- parsing


def _number(value, where: str, path: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where} must be a finite number, got {value!r}", path)
    return float(value)


def _table(raw: dict, key: str, path: Path, allowed: tuple[str, ...]) -> dict:
    table = raw.get(key)
    if not isinstance(table, dict):
        raise InputError(f"missing table [{key}]", path)
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise InputError(f"[{key}] has unknown keys {unknown} (allowed: {list(allowed)})", path)
    return table


def load_keyframes(path: str | Path, leg_names: tuple[str, ...] | None = None) -> KeyframeSource:
    """Parse and check a keyframe file; InputError (naming the file) when it is not usable.

    ``leg_names`` defaults to the named robot's legs."""
    path = Path(path)
    raw = _read(path)
    clip, fps, cycles = _parse_clip(raw, path)
    if leg_names is None:
        leg_names = _robot_legs(clip["robot"], path)
    period, stance = _parse_gait(raw, path, fps, leg_names)
    base_default = _parse_base(raw, path)
    balance_margin = _parse_check(raw, path)
    leg_keys, base_keys = _parse_poses(raw, path, leg_names)
    src = KeyframeSource(
        path=path,
        name=clip["name"],
        robot=clip["robot"],
        skill=clip["skill"],
        licence=clip["licence"],
        fps=fps,
        cycles=cycles,
        period_s=period,
        stance=stance,
        legs=_leg_tracks(leg_keys, leg_names, stance, path),
        base_default=base_default,
        base_keys=_base_tracks(base_keys, path),
        balance_margin=balance_margin,
    )
    for leg, (td, duty) in stance.items():
        stance_keys(src, leg, td, duty)  # raises on missing or inconsistent stance keys
    return src


def _read(path: Path) -> dict:
    """The file's TOML document, with only the known top-level keys."""
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", path) from None
    except UnicodeDecodeError:
        raise InputError("not a text file", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", path) from None
    unknown = sorted(set(raw) - {"clip", "gait", "base", "pose", "check"})
    if unknown:
        raise InputError(f"unknown top-level keys {unknown} (allowed: clip, gait, base, pose, check)", path)
    return raw


def _parse_clip(raw: dict, path: Path) -> tuple[dict, float, int]:
    """[clip]: the table (its strings checked), fps and cycles."""
    clip = _table(raw, "clip", path, ("name", "robot", "skill", "licence", "fps", "cycles"))
    for key in ("name", "robot", "skill", "licence"):
        if not isinstance(clip.get(key), str) or not clip[key]:
            raise InputError(f"[clip] {key} must be a non-empty string", path)
    fps = _number(clip.get("fps"), "[clip] fps", path)
    cycles = clip.get("cycles")
    if fps <= 0:
        raise InputError(f"[clip] fps must be positive, got {fps}", path)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise InputError(f"[clip] cycles must be a positive integer, got {cycles!r}", path)
    return clip, fps, int(cycles)


def _robot_legs(name: str, path: Path) -> tuple[str, ...]:
    """The leg names of the robot [clip] robot names."""
    import robots

    try:
        return robots.load(name).leg_names
    except robots.RobotDescriptionError as exc:
        raise InputError(f"[clip] robot: {exc}", path) from None


def _parse_gait(
    raw: dict, path: Path, fps: float, leg_names: tuple[str, ...]
) -> tuple[float, dict[str, tuple[float, float]]]:
    """[gait]: the period (s) and the stance schedule, leg -> (touchdown phase, duty)."""
    gait = _table(raw, "gait", path, ("period_s", "stance"))
    period = _number(gait.get("period_s"), "[gait] period_s", path)
    if period <= 0:
        raise InputError(f"[gait] period_s must be positive, got {period}", path)
    if period * fps < 4:
        raise InputError(f"[gait] period_s {period} s is under 4 frames at {fps} fps", path)
    stance_raw = gait.get("stance", {})
    if not isinstance(stance_raw, dict):
        raise InputError("[gait] stance must be a table of leg = [touchdown, duty]", path)
    stance: dict[str, tuple[float, float]] = {}
    for leg, pair in stance_raw.items():
        if leg not in leg_names:
            raise InputError(f"[gait.stance] unknown leg '{leg}' (legs: {', '.join(leg_names)})", path)
        if not isinstance(pair, list) or len(pair) != 2:
            raise InputError(f"[gait.stance] {leg} must be [touchdown phase, duty]", path)
        td = _number(pair[0], f"[gait.stance] {leg} touchdown", path)
        duty = _number(pair[1], f"[gait.stance] {leg} duty", path)
        if not 0 <= td < 1:
            raise InputError(f"[gait.stance] {leg} touchdown phase {td} is not in [0, 1)", path)
        if not 0 < duty <= 1:
            raise InputError(f"[gait.stance] {leg} duty {duty} is not in (0, 1]", path)
        stance[leg] = (td, duty)
    return period, stance


def _parse_base(raw: dict, path: Path) -> dict[str, float]:
    """[base]: the base height and angles between keys (height_m required, angles default 0)."""
    base = _table(raw, "base", path, BASE_KEYS)
    base_default = {k: _number(base.get(k, 0.0), f"[base] {k}", path) for k in BASE_KEYS}
    if "height_m" not in base:
        raise InputError("[base] height_m is required", path)
    return base_default


def _parse_check(raw: dict, path: Path) -> float | None:
    """[check] balance_margin_m (m), None when the file does not set it."""
    if "check" not in raw:
        return None
    check = _table(raw, "check", path, ("balance_margin_m",))
    if "balance_margin_m" not in check:
        return None
    balance_margin = _number(check["balance_margin_m"], "[check] balance_margin_m", path)
    if balance_margin < 0:
        raise InputError(f"[check] balance_margin_m must not be negative, got {balance_margin}", path)
    return balance_margin


def _parse_poses(
    raw: dict, path: Path, leg_names: tuple[str, ...]
) -> tuple[dict[str, list[tuple[float, str, tuple[float, float]]]], dict[str, list[tuple[float, float]]]]:
    """[[pose]]: the keys in file order, per leg (phase, kind, pair) and per base quantity (phase, value)."""
    poses = raw.get("pose")
    if not isinstance(poses, list) or not poses:
        raise InputError("no key poses ([[pose]] tables)", path)
    leg_keys: dict[str, list[tuple[float, str, tuple[float, float]]]] = {}
    base_keys: dict[str, list[tuple[float, float]]] = {}
    for i, pose in enumerate(poses):
        where = f"[[pose]] #{i + 1}"
        if not isinstance(pose, dict) or "phase" not in pose:
            raise InputError(f"{where} has no phase", path)
        phase = _number(pose["phase"], f"{where} phase", path)
        if not 0 <= phase < 1:
            raise InputError(f"{where} phase {phase} is not in [0, 1)", path)
        for key, value in pose.items():
            if key == "phase":
                continue
            if key == "base":
                if not isinstance(value, dict) or set(value) - set(BASE_KEYS):
                    raise InputError(f"{where} base must be a table of {', '.join(BASE_KEYS)}", path)
                for bk, bv in value.items():
                    base_keys.setdefault(bk, []).append((phase, _number(bv, f"{where} base.{bk}", path)))
                continue
            if key not in leg_names:
                raise InputError(f"{where} has unknown key '{key}' (legs: {', '.join(leg_names)}, base)", path)
            kind, pair = _parse_leg_key(value, f"{where} {key}", path)
            leg_keys.setdefault(key, []).append((phase, kind, pair))
    return leg_keys, base_keys


def _parse_leg_key(value, where: str, path: Path) -> tuple[str, tuple[float, float]]:
    """One leg's entry in a pose: ("foot", (x, h)) or ("joints", (hfe, kfe))."""
    if not isinstance(value, dict):
        raise InputError(f"{where} must be {{ x, h }} or {{ hfe, kfe }}", path)
    if set(value) == {"x", "h"}:
        kind, pair = "foot", (value["x"], value["h"])
    elif set(value) == {"hfe", "kfe"}:
        kind, pair = "joints", (value["hfe"], value["kfe"])
    else:
        raise InputError(f"{where} must be {{ x, h }} or {{ hfe, kfe }}, got keys {sorted(value)}", path)
    pair = tuple(_number(v, where, path) for v in pair)
    if kind == "foot" and pair[1] < 0:
        raise InputError(f"{where} h = {pair[1]} is below the ground", path)
    return kind, pair


def _leg_tracks(
    leg_keys: dict[str, list[tuple[float, str, tuple[float, float]]]],
    leg_names: tuple[str, ...],
    stance: dict[str, tuple[float, float]],
    path: Path,
) -> dict[str, LegKeys]:
    """Every leg's keys sorted by phase; each leg needs keys of one kind, at distinct phases."""
    legs: dict[str, LegKeys] = {}
    for leg in leg_names:
        keys = sorted(leg_keys.get(leg, []), key=lambda k: k[0])
        if not keys:
            raise InputError(f"leg {leg} has no key in any pose", path)
        kinds = {k[1] for k in keys}
        if len(kinds) > 1:
            raise InputError(f"leg {leg} mixes foot keys and joint keys", path)
        phases = np.array([k[0] for k in keys])
        if np.any(np.diff(phases) < PHASE_EPS):
            raise InputError(f"leg {leg} has two keys at the same phase", path)
        kind = kinds.pop()
        if kind == "joints" and leg in stance:
            raise InputError(
                f"leg {leg} has a stance phase but joint keys: stance feet need foot keys {{ x, h }}", path
            )
        legs[leg] = LegKeys(kind, phases, np.array([k[2] for k in keys], dtype=float))
    return legs


def _base_tracks(
    base_keys: dict[str, list[tuple[float, float]]], path: Path
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every keyed base quantity's (phases, values) sorted by phase, at distinct phases."""
    base_arrays = {}
    for bk, items in base_keys.items():
        items.sort(key=lambda k: k[0])
        phases = np.array([p for p, _ in items])
        if np.any(np.diff(phases) < PHASE_EPS):
            raise InputError(f"base {bk} has two keys at the same phase", path)
        base_arrays[bk] = (phases, np.array([v for _, v in items]))
    return base_arrays


def stance_keys(src: KeyframeSource, leg: str, td: float, duty: float) -> tuple[np.ndarray, np.ndarray]:
    """(touchdown (x, h), lift-off (x, h)) of a stance leg; checks the stance keys."""
    keys = src.legs[leg]
    lo = np.mod(td + duty, 1.0)

    def key_at(phase: float, what: str) -> np.ndarray:
        dist = np.abs(np.mod(keys.phases - phase + 0.5, 1.0) - 0.5)
        hit = np.flatnonzero(dist < PHASE_EPS)
        if not hit.size:
            raise InputError(f"leg {leg} needs a key at its {what} phase {phase:g}", src.path)
        value = keys.values[hit[0]]
        if abs(value[1]) > PHASE_EPS:
            raise InputError(f"leg {leg} key at its {what} phase {phase:g} has h = {value[1]:g}, not 0", src.path)
        return value

    p_td, p_lo = key_at(td, "touchdown"), key_at(lo, "lift-off")
    for phase, value in zip(keys.phases, keys.values, strict=True):
        u = np.mod(phase - td, 1.0)
        if PHASE_EPS < u < duty - PHASE_EPS:
            on_line = p_td + (p_lo - p_td) * (u / duty)
            if np.abs(value - on_line).max() > 1e-9:
                raise InputError(
                    f"leg {leg} key at phase {phase:g} is in stance but off the straight stance line "
                    f"from touchdown to lift-off (expected x = {on_line[0]:.6g}, h = 0)",
                    src.path,
                )
    return p_td, p_lo
