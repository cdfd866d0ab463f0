"""``smsl-dataset robot NAME``: print a robot's facts (joint order, limits, gains)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="show a robot's description (joints, limits, gains)")
    p.add_argument("name", nargs="?", default="solo8", help="robot name (default: solo8)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import robots

    spec = robots.load(args.name)
    print(describe(spec))
    return 0


def describe(spec) -> str:
    """The facts of a robots.RobotSpec, one per line."""
    lines = [
        f"robot        {spec.name}  ({spec.description_file.name})",
        f"urdf         {spec.urdf_path}",
        f"urdf sha256  {spec.urdf_sha256}",
        f"feet         {', '.join(spec.foot_frames)}  (sphere radius {spec.foot_radius} m)",
        f"legs         {', '.join(f'{leg} knee {b:+d}' for leg, b in zip(spec.leg_names, spec.knee_branch, strict=True))}"
        "  (knee branch: sign of KFE the leg IK picks)",
        f"control      kp {spec.control.kp}  kd {spec.control.kd}  action scale {spec.control.action_scale}  "
        f"dt {spec.control.sim_dt} s x {spec.control.substeps} = {spec.control.policy_dt:g} s policy step",
        f"limits       velocity {spec.velocity_limit} rad/s, torque {spec.torque_limit} N m",
        "joint     default   training range      validation range",
    ]
    for i, name in enumerate(spec.joint_names):
        t, v = spec.joint_limits, spec.validation_limits
        lines.append(
            f"{name:8s} {spec.default_pose[i]:+7.3f}   [{t.lower[i]:+6.3f}, {t.upper[i]:+6.3f}]   "
            f"[{v.lower[i]:+6.3f}, {v.upper[i]:+6.3f}]"
        )
    return "\n".join(lines)
