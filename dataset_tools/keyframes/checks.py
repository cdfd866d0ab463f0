"""Checks of a synthesised keyframe motion on Pinocchio's forward kinematics of the output: leg
IK residuals, joint limits, stance feet on the ground and no penetration, no skate, and static
balance (the centre of mass over the support polygon of the stance feet in double support). A
failed check is an InputError naming the keyframe file; a passed one returns the quality figures."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.keyframes.source import ROUND_DECIMALS, KeyframeSource

if TYPE_CHECKING:
    from dataset_tools.keyframes.synthesis import KeyframeMotion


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


def check_motion(src: KeyframeSource, robot, motion: KeyframeMotion, ik_result, cfg: KeyframeCheckConfig) -> dict:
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
