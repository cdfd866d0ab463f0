"""Quality metrics of a retargeted motion (stored in the clip's ``quality``, printed, enforced).

All figures come from Pinocchio forward kinematics of the result (base pose + joints), not from
the targets, so they say what the robot actually does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class QualityThresholds:
    """What ``convert`` refuses (unless --force). Sources in the comments."""

    max_foot_rmse_m: float = 0.03  # feet within 3 cm RMS of their targets (the robot is ~3x smaller than a dog: planar-leg loss)
    max_stance_skate_mps: float = 0.02  # stance foot skate below 2 cm/s: a planted foot the robot can hold still
    max_penetration_m: float = 0.002  # no penetration (2 mm: numerical slack of the IK)
    max_limit_violations: int = 0  # no frame outside the validation limits before clamping
    max_joint_speed_radps: float = 20.0  # DOMAIN.md section 6: joint speed warn > 20 rad/s
    max_knee_flips: int = 0  # the knee stays on its configured branch
    max_rejected_fraction: float = 0.1  # at most 10 % of frames gap-filled
    # Monocular fit: a leg that the camera does not see follows the priors only (a camera above
    # and to the left never sees the far hind foot, whose joints were then 0.29 rad off).
    max_unobserved_fraction: float = 0.1  # at most 10 % of a leg's frames unseen and not interpolated


@dataclass
class QualityReport:
    metrics: dict
    failures: list[str]

    @property
    def ok(self) -> bool:
        return not self.failures


def _frame_runs(frames: np.ndarray, limit: int = 6) -> str:
    """Sorted frame indices -> "12-18, 40, 52-53" (at most ``limit`` runs, then "... (N frames)")."""
    if frames.size == 0:
        return ""
    breaks = np.flatnonzero(np.diff(frames) > 1)
    starts, ends = np.r_[frames[0], frames[breaks + 1]], np.r_[frames[breaks], frames[-1]]
    runs = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, ends, strict=True)]
    more = f", ... ({frames.size} frames)" if len(runs) > limit else ""
    return ", ".join(runs[:limit]) + more


def _where(values: np.ndarray, limit: float, names, unit: str, offset: int = 0) -> dict[str, str]:
    """values (T, K) per frame and leg/joint (NaN: not measured): for each column above ``limit``,
    its frames and worst value."""
    out = {}
    for k, name in enumerate(names):
        col = values[:, k]
        bad = np.flatnonzero(np.nan_to_num(col, nan=-np.inf) > limit)
        if bad.size:
            worst = int(bad[np.argmax(col[bad])])
            out[name] = (f"frames {_frame_runs(bad + offset)}: worst {col[worst]:.4g} {unit} at frame {worst + offset} "
                         f"(limit {limit:g})")
    return out


def compute_metrics(result, robot, kin=None, thresholds: QualityThresholds | None = None) -> dict:
    """The figures; with ``thresholds``, also ``failing``: per gate, which legs/joints break it in
    which frames and by how much."""
    from dataset_tools.retarget.kinematics import RobotKinematics

    kin = kin or RobotKinematics(robot)
    fps = 1.0 / float(np.median(np.diff(result.t))) if len(result.t) > 1 else 1.0
    feet = kin.feet(result.base_pos, result.base_quat_xyzw, result.q)
    err = np.linalg.norm(feet - result.feet_target, axis=-1)
    height = feet[..., 2] - robot.foot_radius
    stance = result.stance
    if len(feet) > 1:
        # Skate: horizontal speed of a foot between two consecutive stance frames.
        v = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * fps
        both = stance[1:] & stance[:-1]
        skate = v[both]
        qd = np.diff(result.q, axis=0) * fps
        qdd = np.diff(result.q, n=2, axis=0) * fps**2 if len(feet) > 2 else np.zeros((0, result.q.shape[1]))
    else:
        v, both = np.zeros((0, stance.shape[1])), np.zeros((0, stance.shape[1]), bool)
        skate, qd, qdd = np.zeros(0), np.zeros((0, result.q.shape[1])), np.zeros((0, result.q.shape[1]))
    kfe = result.q[:, [robot.joint_names.index(f"{leg}_KFE") for leg in robot.leg_names]]
    branch = np.array(robot.knee_branch)
    off_branch = np.sign(kfe) * branch < 0
    flips = int(np.sum(off_branch[1:] != off_branch[:-1])) + int(off_branch[0].sum())
    unobserved = getattr(result, "unobserved", None)
    seen = {} if unobserved is None else {
        "unobserved_leg_fraction": dict(zip(robot.leg_names, unobserved.mean(axis=0).round(4).tolist(), strict=True))}
    failing = {}
    if thresholds is not None:
        legs = robot.leg_names
        skate_leg = np.where(both, v, np.nan)
        gates = {
            "stance_skate_mean_mps": {leg: f"mean {np.nanmean(skate_leg[:, k]):.4g} m/s over its stance; " + w
                                      for k, leg in enumerate(legs)
                                      if (w := _where(skate_leg[:, [k]], thresholds.max_stance_skate_mps, [leg], "m/s", 1).get(leg))},
            "foot_target_rmse_m": _where(err, thresholds.max_foot_rmse_m, legs, "m"),
            "max_penetration_m": _where(-height, thresholds.max_penetration_m, legs, "m"),
            "peak_joint_speed_radps": _where(np.abs(qd), thresholds.max_joint_speed_radps, robot.joint_names, "rad/s", 1),
            "limit_violation_frames": _where(result.limit_flags.astype(float), 0.5, robot.joint_names, "(flag)"),
        }
        failing = {"failing": {g: w for g, w in gates.items() if w}}
    retimed = {"retime_factor": float(getattr(result, "retime_factor", 1.0))}
    return seen | retimed | failing | {
        "frames": int(len(result.t)),
        "scale": float(result.scale),
        "foot_target_rmse_m": float(np.sqrt(np.mean(err**2))),
        "foot_target_max_m": float(err.max(initial=0.0)),
        "lateral_residual_rms_m": float(np.sqrt(np.mean(result.lateral_residual**2))),
        "lateral_residual_max_m": float(np.abs(result.lateral_residual).max(initial=0.0)),
        "reach_residual_max_m": float(result.reach_residual.max(initial=0.0)),
        "stance_fraction": stance.mean(axis=0).round(4).tolist(),
        "stance_skate_mean_mps": float(skate.mean()) if skate.size else 0.0,
        "stance_skate_max_mps": float(skate.max()) if skate.size else 0.0,
        "min_foot_height_m": float(height.min()),
        "max_penetration_m": float(max(0.0, -height.min())),
        "limit_violation_frames": int(result.limit_flags.any(axis=1).sum()),
        "peak_joint_speed_radps": float(np.abs(qd).max(initial=0.0)),
        "peak_joint_accel_radps2": float(np.abs(qdd).max(initial=0.0)),
        "knee_branch_flips": flips,
        "rejected_frames": int(result.rejected.sum()),
    }


def check_metrics(metrics: dict, thresholds: QualityThresholds = QualityThresholds()) -> QualityReport:
    th = thresholds
    fails = []
    checks = [
        ("foot_target_rmse_m", th.max_foot_rmse_m), ("stance_skate_mean_mps", th.max_stance_skate_mps),
        ("max_penetration_m", th.max_penetration_m), ("limit_violation_frames", th.max_limit_violations),
        ("peak_joint_speed_radps", th.max_joint_speed_radps), ("knee_branch_flips", th.max_knee_flips),
    ]
    where = metrics.get("failing", {})
    for key, limit in checks:
        if metrics[key] > limit:
            detail = "; ".join(f"{name} {text}" for name, text in where.get(key, {}).items())
            fails.append(f"{key} {metrics[key]:.4g} > {limit:g}" + (f" ({detail})" if detail else ""))
    for leg, share in metrics.get("unobserved_leg_fraction", {}).items():
        if share > th.max_unobserved_fraction:
            fails.append(f"leg {leg} unobserved in {share:.0%} of frames > {th.max_unobserved_fraction:.0%} "
                         "(the camera does not see it: its joints follow the priors only)")
    frac = metrics["rejected_frames"] / max(metrics["frames"], 1)
    if frac > th.max_rejected_fraction:
        fails.append(f"rejected frames {frac:.1%} > {th.max_rejected_fraction:.0%}")
    return QualityReport(metrics, fails)


def format_metrics(metrics: dict) -> str:
    """One line per figure, for the console and the test log."""
    lines = []
    for k, v in metrics.items():
        if k == "failing":
            for gate, where in v.items():
                lines += [f"  {gate} fails: {name} {text}" for name, text in where.items()]
            continue
        lines.append(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return "\n".join(lines)


def thresholds_dict(th: QualityThresholds) -> dict:
    return asdict(th)
