"""Keyframe source: a gait posed by hand in a TOML file -> an expert clip.

A keyframe file describes one periodic skill as a researcher would pose a robot: the timing of a
gait cycle (which foot is on the ground when), a few key poses over the cycle (each leg either as
a foot position relative to its hip or as joint angles), and the base's height and orientation.
``keyframes_to_clip`` interpolates it smoothly and periodically, solves the legs with the analytic
planar-leg IK (``dataset_tools.retarget.leg_ik``), checks the result with Pinocchio (stance feet on
the ground, no penetration, no skate, joint limits, the centre of mass over the support in double
support) and returns a ``Clip`` whose metadata records its provenance (file name, sha256,
parameters) and the check figures.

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

Static balance (``support_distance``): per frame, the distance of the whole-body centre of mass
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset_tools.clips.clip import Clip, source_provenance
from dataset_tools.files import InputError
from dataset_tools.rotations import quat_to_matrix

FORMAT = "smsl-keyframes"
CONVERTER = "smsl-dataset keyframes"
ROUND_DECIMALS = 9  # output rounding: 1e-9 rad (see the module docstring)
_PHASE_EPS = 1e-9  # phases closer than this are the same phase


@dataclass(frozen=True)
class KeyframeCheckConfig:
    """Tolerances of the Pinocchio check of a synthesised motion (all m unless noted)."""

    # Stance feet on the ground: the foot sphere's bottom within 1 um of z = 0 (construction is
    # exact; the margin covers the 1e-9 rad output rounding x 0.3 m leg).
    contact_tolerance: float = 1e-6
    # Skate: a stance foot's horizontal drift over its stance relative to the other stance feet.
    skate_tolerance: float = 1e-4  # 0.1 mm
    ik_tolerance: float = 1e-9  # lateral and reach residuals of the leg IK
    # Joint limits: the robot's validation limits (robots/<robot>.toml), checked as they are.
    # Static balance in double support: the ground projection of the whole-body centre of mass
    # within this distance of the stance feet's support polygon. The Solo8's feet are spheres, so
    # two feet support on a line with no width and the margin is a tolerance on the figure, not a
    # foot size: 5 mm is what a 0.7 deg lean moves the CoM of the upright biped (0.43 m above its
    # feet), and above the 3 mm half of the 6 mm the support line moves relative to the body in
    # the biped's 30 ms double support at 0.2 m/s. A keyframe file's [check] balance_margin_m
    # replaces it (e.g. a dynamic trot, whose diagonal support line passes under the CoM once
    # per stance).
    balance_margin: float = 0.005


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


@dataclass
class KeyframeMotion:
    """A synthesised motion and the world-frame quantities the check needs."""

    phase: np.ndarray  # (T,) cycle phase of each frame
    q: np.ndarray  # (T, n) rad
    base_quat_xyzw: np.ndarray  # (T, 4)
    base_height: np.ndarray  # (T,) m
    stance: np.ndarray  # (T, L) bool, by the schedule
    feet_world: np.ndarray  # (T, L, 3) m, Pinocchio FK of the output (base above the origin)
    com_world: np.ndarray  # (T, 3) m, whole-body centre of mass (Pinocchio), same frame
    quality: dict = field(default_factory=dict)


# ---------------------------------------------------------------- parsing


_BASE_KEYS = ("height_m", "roll_deg", "pitch_deg")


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
    if leg_names is None:
        import robots

        try:
            leg_names = robots.load(clip["robot"]).leg_names
        except robots.RobotDescriptionError as exc:
            raise InputError(f"[clip] robot: {exc}", path) from None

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

    base = _table(raw, "base", path, _BASE_KEYS)
    base_default = {k: _number(base.get(k, 0.0), f"[base] {k}", path) for k in _BASE_KEYS}
    if "height_m" not in base:
        raise InputError("[base] height_m is required", path)

    balance_margin = None
    if "check" in raw:
        check = _table(raw, "check", path, ("balance_margin_m",))
        if "balance_margin_m" in check:
            balance_margin = _number(check["balance_margin_m"], "[check] balance_margin_m", path)
            if balance_margin < 0:
                raise InputError(f"[check] balance_margin_m must not be negative, got {balance_margin}", path)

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
                if not isinstance(value, dict) or set(value) - set(_BASE_KEYS):
                    raise InputError(f"{where} base must be a table of {', '.join(_BASE_KEYS)}", path)
                for bk, bv in value.items():
                    base_keys.setdefault(bk, []).append((phase, _number(bv, f"{where} base.{bk}", path)))
                continue
            if key not in leg_names:
                raise InputError(f"{where} has unknown key '{key}' (legs: {', '.join(leg_names)}, base)", path)
            if not isinstance(value, dict):
                raise InputError(f"{where} {key} must be {{ x, h }} or {{ hfe, kfe }}", path)
            if set(value) == {"x", "h"}:
                kind, pair = "foot", (value["x"], value["h"])
            elif set(value) == {"hfe", "kfe"}:
                kind, pair = "joints", (value["hfe"], value["kfe"])
            else:
                raise InputError(f"{where} {key} must be {{ x, h }} or {{ hfe, kfe }}, got keys {sorted(value)}", path)
            pair = tuple(_number(v, f"{where} {key}", path) for v in pair)
            if kind == "foot" and pair[1] < 0:
                raise InputError(f"{where} {key} h = {pair[1]} is below the ground", path)
            leg_keys.setdefault(key, []).append((phase, kind, pair))

    legs: dict[str, LegKeys] = {}
    for leg in leg_names:
        keys = sorted(leg_keys.get(leg, []), key=lambda k: k[0])
        if not keys:
            raise InputError(f"leg {leg} has no key in any pose", path)
        kinds = {k[1] for k in keys}
        if len(kinds) > 1:
            raise InputError(f"leg {leg} mixes foot keys and joint keys", path)
        phases = np.array([k[0] for k in keys])
        if np.any(np.diff(phases) < _PHASE_EPS):
            raise InputError(f"leg {leg} has two keys at the same phase", path)
        kind = kinds.pop()
        if kind == "joints" and leg in stance:
            raise InputError(
                f"leg {leg} has a stance phase but joint keys: stance feet need foot keys {{ x, h }}", path
            )
        legs[leg] = LegKeys(kind, phases, np.array([k[2] for k in keys], dtype=float))
    base_arrays = {}
    for bk, items in base_keys.items():
        items.sort(key=lambda k: k[0])
        phases = np.array([p for p, _ in items])
        if np.any(np.diff(phases) < _PHASE_EPS):
            raise InputError(f"base {bk} has two keys at the same phase", path)
        base_arrays[bk] = (phases, np.array([v for _, v in items]))

    src = KeyframeSource(
        path=path,
        name=clip["name"],
        robot=clip["robot"],
        skill=clip["skill"],
        licence=clip["licence"],
        fps=fps,
        cycles=int(cycles),
        period_s=period,
        stance=stance,
        legs=legs,
        base_default=base_default,
        base_keys=base_arrays,
        balance_margin=balance_margin,
    )
    for leg, (td, duty) in stance.items():
        _stance_keys(src, leg, td, duty)  # raises on missing or inconsistent stance keys
    return src


# ---------------------------------------------------------------- interpolation


def _fc_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    """Fritsch-Carlson slope at a key between secants d0 (length h0) and d1 (length h1)."""
    if d0 * d1 <= 0:
        return 0.0
    w0, w1 = 2 * h1 + h0, h1 + 2 * h0
    return (w0 + w1) / (w0 / d0 + w1 / d1)


def hermite(xk: np.ndarray, yk: np.ndarray, mk: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Cubic Hermite through (xk, yk) with slopes mk, at x (clamped to [xk[0], xk[-1]])."""
    x = np.clip(np.asarray(x, dtype=float), xk[0], xk[-1])
    i = np.clip(np.searchsorted(xk, x, side="right") - 1, 0, len(xk) - 2)
    h = xk[i + 1] - xk[i]
    s = (x - xk[i]) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * yk[i] + h10 * h * mk[i] + h01 * yk[i + 1] + h11 * h * mk[i + 1]


def periodic_pchip(phases: np.ndarray, values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Periodic monotone cubic Hermite (period 1) through keys (K,), (K, ...) at ``phase`` (T,).

    One key gives a constant; between two keys the curve never leaves their range."""
    phases = np.asarray(phases, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(phases) == 1:
        return np.broadcast_to(values[0], (len(phase), *values.shape[1:])).copy()
    xk = np.concatenate([[phases[-1] - 1], phases, [phases[0] + 1]])
    yk = np.concatenate([values[-1:], values, values[:1]])
    out = np.empty((len(phase), *values.shape[1:]))
    flat_y = yk.reshape(len(xk), -1)
    flat_out = out.reshape(len(phase), -1)
    h = np.diff(xk)
    for c in range(flat_y.shape[1]):
        d = np.diff(flat_y[:, c]) / h
        m = np.zeros(len(xk))
        for k in range(1, len(xk) - 1):
            m[k] = _fc_slope(h[k - 1], h[k], d[k - 1], d[k])
        m[0], m[-1] = m[-2], m[1]  # the wrapped keys repeat the last and first key
        # The curve over [phases[0], phases[0] + 1) covers one period; query in that window.
        p = phases[0] + np.mod(np.asarray(phase) - phases[0], 1.0)
        flat_out[:, c] = hermite(xk, flat_y[:, c], m, p)
    return out


def _stance_keys(src: KeyframeSource, leg: str, td: float, duty: float) -> tuple[np.ndarray, np.ndarray]:
    """(touchdown (x, h), lift-off (x, h)) of a stance leg; checks the stance keys."""
    keys = src.legs[leg]
    lo = np.mod(td + duty, 1.0)

    def key_at(phase: float, what: str) -> np.ndarray:
        dist = np.abs(np.mod(keys.phases - phase + 0.5, 1.0) - 0.5)
        hit = np.flatnonzero(dist < _PHASE_EPS)
        if not hit.size:
            raise InputError(f"leg {leg} needs a key at its {what} phase {phase:g}", src.path)
        value = keys.values[hit[0]]
        if abs(value[1]) > _PHASE_EPS:
            raise InputError(f"leg {leg} key at its {what} phase {phase:g} has h = {value[1]:g}, not 0", src.path)
        return value

    p_td, p_lo = key_at(td, "touchdown"), key_at(lo, "lift-off")
    for phase, value in zip(keys.phases, keys.values, strict=True):
        u = np.mod(phase - td, 1.0)
        if _PHASE_EPS < u < duty - _PHASE_EPS:
            on_line = p_td + (p_lo - p_td) * (u / duty)
            if np.abs(value - on_line).max() > 1e-9:
                raise InputError(
                    f"leg {leg} key at phase {phase:g} is in stance but off the straight stance line "
                    f"from touchdown to lift-off (expected x = {on_line[0]:.6g}, h = 0)",
                    src.path,
                )
    return p_td, p_lo


def _stance_leg_track(src: KeyframeSource, leg: str, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, h) (T, 2) and stance mask (T,) of a foot leg with a stance phase."""
    td, duty = src.stance[leg]
    p_td, p_lo = _stance_keys(src, leg, td, duty)
    keys = src.legs[leg]
    u = np.mod(phase - td, 1.0)
    u = np.where(u > 1 - _PHASE_EPS, 0.0, u)
    stance = u <= duty + _PHASE_EPS
    out = np.empty((len(phase), 2))
    s = np.clip(u / duty, 0.0, 1.0)
    out[stance] = p_td + (p_lo - p_td) * s[stance, None]
    # Swing: from lift-off (u = duty) to the next touchdown (u = 1), through the swing keys.
    ku = np.mod(keys.phases - td, 1.0)
    inner = (ku > duty + _PHASE_EPS) & (ku < 1 - _PHASE_EPS)
    order = np.argsort(ku[inner])
    xk = np.concatenate([[duty], ku[inner][order], [1.0]])
    yk = np.concatenate([p_lo[None], keys.values[inner][order], p_td[None]])
    v_stance = (p_lo[0] - p_td[0]) / duty  # dx / dphase on the ground
    sw = ~stance
    if not sw.any():  # duty 1: the foot never lifts
        return out, stance
    for c, end_slope in ((0, v_stance), (1, 0.0)):
        h = np.diff(xk)
        d = np.diff(yk[:, c]) / h
        m = np.empty(len(xk))
        m[0] = m[-1] = end_slope
        for k in range(1, len(xk) - 1):
            m[k] = _fc_slope(h[k - 1], h[k], d[k - 1], d[k])
        out[sw, c] = hermite(xk, yk[:, c], m, u[sw])
    return out, stance


def frame_phases(src: KeyframeSource) -> np.ndarray:
    """(T,) cycle phase of each frame; exact fractions when a cycle is a whole number of frames."""
    k = np.arange(src.num_frames)
    fpc = src.frames_per_cycle
    if abs(fpc - round(fpc)) < 1e-9:
        n = int(round(fpc))
        return (k % n) / n
    return np.mod(k / src.fps / src.period_s, 1.0)


def _base_track(src: KeyframeSource, phase: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for key in _BASE_KEYS:
        if key in src.base_keys:
            out[key] = periodic_pchip(*src.base_keys[key], phase)
        else:
            out[key] = np.full(len(phase), src.base_default[key])
    return out


# ---------------------------------------------------------------- synthesis and check


def synthesize(src: KeyframeSource, robot=None, config: KeyframeCheckConfig | None = None) -> KeyframeMotion:
    """Interpolate, solve the legs and check the motion; InputError (naming the file) on a failed check."""
    import robots as robots_pkg
    from dataset_tools.retarget.leg_ik import LegIK
    from dataset_tools.rotations import quat_from_rpy

    robot = robot or robots_pkg.load(src.robot)
    cfg = config or KeyframeCheckConfig()
    ik = LegIK.from_robot(robot)
    phase = frame_phases(src)
    T, L = len(phase), len(ik.legs)
    base = _base_track(src, phase)
    rpy = np.stack([np.radians(base["roll_deg"]), np.radians(base["pitch_deg"]), np.zeros(T)], axis=-1)
    quat = quat_from_rpy(rpy)
    quat = np.round(quat / np.linalg.norm(quat, axis=1, keepdims=True), ROUND_DECIMALS)
    R = quat_to_matrix(quat)  # normalises first
    height = base["height_m"]
    base_pos = np.stack([np.zeros(T), np.zeros(T), height], axis=-1)

    stance = np.zeros((T, L), dtype=bool)
    feet_base = np.zeros((T, L, 3))
    q = np.zeros((T, robot.num_joints))
    foot_legs = []
    for k, leg in enumerate(ik.legs):
        keys = src.legs[leg.name]
        if keys.kind == "joints":
            angles = periodic_pchip(keys.phases, keys.values, phase)
            q[:, leg.hfe_index], q[:, leg.kfe_index] = angles[:, 0], angles[:, 1]
            continue
        foot_legs.append(leg.name)
        if leg.name in src.stance:
            xh, stance[:, k] = _stance_leg_track(src, leg.name, phase)
        else:
            xh = periodic_pchip(keys.phases, keys.values, phase)
        hip_world = base_pos + np.einsum("tij,j->ti", R, leg.hip)
        n = R[:, :, 1]  # the leg plane's normal (base y axis) in the world
        dx = xh[:, 0]
        dz = robot.foot_radius + xh[:, 1] - hip_world[:, 2]
        dy = (leg.lateral_offset - n[:, 0] * dx - n[:, 2] * dz) / n[:, 1]
        target_world = hip_world + np.stack([dx, dy, dz], axis=-1)
        feet_base[:, k] = np.einsum("tji,tj->ti", R, target_world - base_pos)
    result = ik.solve(feet_base, q_init=q, legs=tuple(foot_legs))
    q = np.round(result.q, ROUND_DECIMALS)

    feet_world, com_world = _pinocchio_feet_and_com(robot, base_pos, quat, q)
    motion = KeyframeMotion(
        phase=phase,
        q=q,
        base_quat_xyzw=quat,
        base_height=height,
        stance=stance,
        feet_world=feet_world,
        com_world=com_world,
    )
    motion.quality = _check(src, robot, motion, result, cfg)
    return motion


def _pinocchio_feet_and_com(
    robot, base_pos: np.ndarray, quat: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio FK of the output: foot frames (T, L, 3) m and the whole-body centre of mass
    (T, 3) m (``pinocchio.centerOfMass`` of the full configuration), both in the world."""
    import pinocchio as pin

    model = robot.pinocchio_model()
    data = model.createData()
    ids = [model.getFrameId(f) for f in robot.foot_frames]
    feet = np.empty((len(q), len(ids), 3))
    com = np.empty((len(q), 3))
    unit = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    for t in range(len(q)):
        com[t] = pin.centerOfMass(model, data, np.concatenate([base_pos[t], unit[t], q[t]]))  # runs the FK
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(ids):
            feet[t, k] = data.oMf[fid].translation
    return feet, com


def support_distance(point: np.ndarray, contacts: np.ndarray) -> float:
    """m: distance of ``point`` (2,) from the support polygon of ``contacts`` (k, 2), the convex
    hull of the contact points (k = 2: the segment between them, k = 1: the point); 0 inside or
    on its boundary; inf for k = 0 (no support)."""
    p = np.asarray(point, dtype=float)
    pts = np.asarray(contacts, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return float("inf")
    hull = _convex_hull(pts)
    if len(hull) == 1:
        return float(np.linalg.norm(p - hull[0]))
    edges = list(zip(hull, np.roll(hull, -1, axis=0), strict=True)) if len(hull) > 2 else [(hull[0], hull[1])]
    if len(hull) > 2:
        cross = [(b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) for a, b in edges]
        if min(cross) >= 0:  # counter-clockwise hull: inside every edge
            return 0.0
    return float(min(_segment_distance(p, a, b) for a, b in edges))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def _convex_hull(pts: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Counter-clockwise convex hull (h, 2) of points (k, 2) (monotone chain); collinear points
    give the segment's two ends, coincident points one point."""
    order = sorted({(float(x), float(y)) for x, y in pts})
    if len(order) <= 2:
        return np.array(order)

    def chain(points):
        out: list[tuple[float, float]] = []
        for pt in points:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (pt[1] - ay) - (by - ay) * (pt[0] - ax) > eps:
                    break
                out.pop()
            out.append(pt)
        return out

    lower, upper = chain(order), chain(order[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _balance(src: KeyframeSource, robot, motion: KeyframeMotion, margin: float) -> dict:
    """Per-frame distance of the CoM's ground projection from the stance feet's support polygon;
    InputError when a double-support frame exceeds ``margin``. Returns the quality figures."""
    dist = np.array(
        [
            support_distance(motion.com_world[t, :2], motion.feet_world[t, motion.stance[t], :2])
            for t in range(len(motion.q))
        ]
    )
    n_stance = motion.stance.sum(axis=1)
    double = n_stance >= 2
    over = double & (dist > margin)
    if over.any():
        t = int(np.flatnonzero(over)[0])
        feet = ", ".join(f for f, s in zip(robot.foot_frames, motion.stance[t], strict=True) if s)
        raise InputError(
            f"centre of mass is {dist[t] * 1000:.1f} mm outside the support of the stance feet ({feet}) at "
            f"phase {motion.phase[t]:.4f}, over the {margin * 1000:g} mm balance margin of double support",
            src.path,
        )

    def worst(values: np.ndarray, mask: np.ndarray) -> float | None:
        return _round(float(values[mask].max()), 6) if mask.any() else None

    single = n_stance == 1
    # Along the heading (+x) in single support: how far the stance foot is ahead of or behind the
    # CoM (the part of the distance a walk's stride controls; the rest is the foot's fixed
    # lateral offset from the body's middle plane).
    ahead = np.zeros(len(dist))
    if single.any():
        rows = np.flatnonzero(single)
        cols = np.argmax(motion.stance[rows], axis=1)
        ahead[rows] = np.abs(motion.feet_world[rows, cols, 0] - motion.com_world[rows, 0])
    return {
        "check": "pinocchio.centerOfMass projected on the ground vs the support polygon of the stance feet",
        "margin_m": margin,
        "max_double_support_m": worst(dist, double),
        "max_single_support_m": worst(dist, single),
        "max_single_support_along_heading_m": worst(ahead, single),
        "com_support_distance_m": [None if not np.isfinite(d) else _round(float(d), 6) for d in dist],
    }


def _check(src: KeyframeSource, robot, motion: KeyframeMotion, ik_result, cfg: KeyframeCheckConfig) -> dict:
    path = src.path
    phase_of = motion.phase
    legs = robot.leg_names
    lat = np.abs(ik_result.lateral_residual)
    if lat.max(initial=0) > cfg.ik_tolerance:
        t, k = np.unravel_index(np.argmax(lat), lat.shape)
        raise InputError(
            f"leg {legs[k]} target off its leg plane by {lat[t, k]:.3g} m at phase {phase_of[t]:.4f}", path
        )
    reach = ik_result.reach_residual
    if reach.max(initial=0) > cfg.ik_tolerance:
        t, k = np.unravel_index(np.argmax(reach), reach.shape)
        raise InputError(
            f"leg {legs[k]} foot target out of reach by {reach[t, k]:.4f} m at phase {phase_of[t]:.4f}", path
        )
    lim = robot.validation_limits
    low, high = motion.q < lim.lower - 1e-12, motion.q > lim.upper + 1e-12
    if (low | high).any():
        t, j = np.argwhere(low | high)[0]
        raise InputError(
            f"{robot.joint_names[j]} = {motion.q[t, j]:.4f} rad at phase {phase_of[t]:.4f} is outside the "
            f"validation limits [{lim.lower[j]:g}, {lim.upper[j]:g}] of robots/{robot.name}.toml",
            path,
        )
    bottom = motion.feet_world[:, :, 2] - robot.foot_radius  # foot sphere bottom above the ground
    if (bottom < -cfg.contact_tolerance).any():
        t, k = np.argwhere(bottom < -cfg.contact_tolerance)[0]
        raise InputError(
            f"{robot.foot_frames[k]} is {-bottom[t, k] * 1000:.2f} mm below the ground at phase {phase_of[t]:.4f}", path
        )
    st = motion.stance
    off = np.where(st, np.abs(bottom), 0.0)
    if (off > cfg.contact_tolerance).any():
        t, k = np.argwhere(off > cfg.contact_tolerance)[0]
        raise InputError(
            f"{robot.foot_frames[k]} is in stance but {bottom[t, k] * 1000:.3f} mm above the ground at phase "
            f"{phase_of[t]:.4f}",
            path,
        )
    drift, speed = _skate(motion, 1.0 / src.fps)
    if drift.max(initial=0) > cfg.skate_tolerance:
        k = int(np.argmax(drift))
        raise InputError(
            f"{robot.foot_frames[k]} skates {drift[k] * 1000:.2f} mm during a stance relative to the other stance feet",
            path,
        )
    margin = src.balance_margin if src.balance_margin is not None else cfg.balance_margin
    balance = _balance(src, robot, motion, margin)
    swing_clearance = np.where(st, np.inf, bottom).min(axis=0)
    r = ROUND_DECIMALS
    return {
        "check": "pinocchio forward kinematics of the output",
        "max_stance_height_error_m": _round(float(off.max(initial=0)), r),
        "min_foot_height_m": _round(float(bottom.min()), r),
        "max_skate_m": _round(float(drift.max(initial=0)), r),
        "max_ik_lateral_residual_m": _round(float(lat.max(initial=0)), r),
        "max_ik_reach_residual_m": _round(float(reach.max(initial=0)), r),
        "min_limit_margin_rad": _round(float(np.minimum(motion.q - lim.lower, lim.upper - motion.q).min()), 6),
        "base_speed_mps": _round(speed, 6),
        "min_swing_height_m": {
            f: _round(float(c), 6) for f, c in zip(robot.foot_frames, swing_clearance, strict=True) if np.isfinite(c)
        },
        "balance": balance,
    }


def _round(value: float, digits: int) -> float:
    """round() without a negative zero, so that quality figures read 0.0."""
    return round(float(value), digits) + 0.0


def _skate(motion: KeyframeMotion, dt: float) -> tuple[np.ndarray, float]:
    """Per foot the largest horizontal drift (m) over one stance relative to the body motion implied
    by all stance feet, and the mean implied base speed along +x (m/s).

    Between two frames the base moves by minus the mean displacement (relative to the base) of the
    feet in stance at both frames; a foot that stays planted has exactly that displacement."""
    rel = motion.feet_world[:, :, :2]  # base above the origin: world xy = xy relative to the base
    T, L = motion.stance.shape
    both = motion.stance[1:] & motion.stance[:-1]
    step = np.diff(rel, axis=0)  # (T-1, L, 2)
    base_step = np.zeros((T - 1, 2))
    acc = np.zeros((L, 2))
    drift = np.zeros(L)
    last = np.zeros(2)
    for t in range(T - 1):
        s = both[t]
        if s.any():
            last = -step[t, s].mean(axis=0)
        base_step[t] = last
        acc = np.where(s[:, None], acc + step[t] + last, 0.0)
        drift = np.maximum(drift, np.linalg.norm(acc, axis=1))
    return drift, float(base_step[:, 0].sum() / ((T - 1) * dt)) if T > 1 else 0.0


# ---------------------------------------------------------------- clips


def keyframes_to_clip(path: str | Path, config: KeyframeCheckConfig | None = None) -> Clip:
    """The clip a keyframe file describes (checked; InputError naming the file when it fails)."""
    import robots
    from dataset_tools.clips.mcap_io import _version

    src = load_keyframes(path)
    robot = robots.load(src.robot)
    motion = synthesize(src, robot, config)
    t_ns = np.round(np.arange(src.num_frames) * (1e9 / src.fps)).astype(np.int64)
    parameters = {"fps": src.fps, "cycles": src.cycles, "period_s": src.period_s, "round_decimals": ROUND_DECIMALS}
    meta = {
        "name": src.name,
        "licence": src.licence,
        "converter": CONVERTER,
        "converter_version": _version(),
        "source": source_provenance(src.path, FORMAT, parameters),
        "quality": motion.quality,
        "gait": {
            "period_s": src.period_s,
            "stance": {leg: list(v) for leg, v in sorted(src.stance.items())},
            "base_height_m": [round(float(motion.base_height.min()), 6), round(float(motion.base_height.max()), 6)],
        },
    }
    return Clip(
        robot=src.robot,
        joint_names=robot.joint_names,
        fps=src.fps,
        t_ns=t_ns,
        q=motion.q,
        base_quat_xyzw=motion.base_quat_xyzw,
        skill=src.skill,
        meta=meta,
    )


def convert_keyframes(path: str | Path, out: str | Path, config: KeyframeCheckConfig | None = None) -> Clip:
    """Keyframe file -> clip file (atomic write). The entry point for ``smsl-dataset keyframes`` and
    for a ``convert`` dispatcher on ``.toml`` keyframe files."""
    from dataset_tools.clips.mcap_io import save_clip

    clip = keyframes_to_clip(path, config)
    save_clip(clip, out)
    return clip


def build_clips(
    sources: list[str | Path],
    out_dir: str | Path,
    plot_dir: str | Path | None = None,
    progress: bool = True,
) -> list[Path]:
    """Convert every keyframe file to ``out_dir/<file stem>.mcap`` (and a plot
    ``plot_dir/<stem>.png`` when given); what ``make motions`` runs. Returns the clip paths."""
    from tqdm import tqdm

    out_dir = Path(out_dir)
    written = []
    for src in tqdm(sorted(Path(s) for s in sources), desc="keyframes", unit="clip", disable=not progress):
        out = out_dir / f"{src.stem}.mcap"
        clip = convert_keyframes(src, out)
        if plot_dir is not None:
            from dataset_tools.render.plot import plot_clip

            plot_clip(clip, Path(plot_dir) / f"{src.stem}.png", title=f"{clip.meta['name']} ({clip.skill}, {src.name})")
        written.append(out)
    return written
