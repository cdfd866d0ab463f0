"""``smsl-train demo``: the main job on the embedded default (what `make demo` runs).

At this stage: load the Solo8, simulate it standing under PD and after a drop, print a summary.
Later stages extend it to the whole chain (clips -> training -> evaluation -> export).
"""

from __future__ import annotations

import argparse

import robots
from robots.checks import simulate_standing


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the demo chain on the embedded default (CPU MuJoCo, local files)")
    p.add_argument("--robot", default="solo8")
    p.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per standing check")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    spec = robots.load(args.robot)
    model = spec.mujoco_model()
    print(f"[1/2] robot {spec.name}: {spec.num_joints} joints {', '.join(spec.joint_names)}")
    print(f"      MuJoCo model: {model.nbody} bodies, {model.ngeom} geoms, {model.nu} PD actuators "
          f"(kp {spec.control.kp}, kd {spec.control.kd}, |tau| <= {spec.torque_limit} N m), "
          f"dt {model.opt.timestep} s, mass {model.body_mass.sum():.3f} kg")
    print("[2/2] standing checks under PD at the default pose")
    ok = True
    for drop in (0.0, 0.10):
        result = simulate_standing(spec, seconds=args.seconds, drop_height=drop)
        ok &= result.finite and result.min_height > 0.15
        print(f"      {result.summary()}")
    print("demo: " + ("robot stands: OK" if ok else "robot FELL: check the description"))
    return 0 if ok else 1
