"""Retargeting IK throughput on one core: the analytic planar-leg IK and the Pinocchio whole-body
damped least squares IK, frames per second (targets: >= 20,000 and >= 1,000 frames/s;
GMR, a public retargeter, is reported at 35-70 frames/s).

Input: the shipped trot's foot targets (keyframe source motions/sources/trot_forward.toml, base
moving at its speed), tiled to the frame count. References, measured in the same run:
- analytic: the same solver called frame by frame in a Python loop (what vectorisation buys);
- body IK: the same solver with a cold start on every frame (default pose, 20 steps), i.e.
  without the warm start from the previous frame.
Both IKs are checked against the clip's joints (exact targets). Prints
``name: value unit (reference: value unit, ratio R)``.

    python bench/bench_retarget.py [--frames 100000] [--body-frames 3000] [--reference-frames 300]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def trot_targets():
    import robots
    from dataset_tools.keyframes import keyframes_to_clip
    from dataset_tools.render.playback import playback_qpos
    from dataset_tools.retarget.kinematics import RobotKinematics, quat_to_matrix

    solo = robots.load("solo8")
    clip = keyframes_to_clip(REPO / "motions/sources/trot_forward.toml")
    t = clip.t_s
    base = np.c_[clip.meta["quality"]["base_speed_mps"] * t, np.zeros_like(t), playback_qpos(clip, solo)[:, 2]]
    kin = RobotKinematics(solo)
    feet = kin.feet(base, clip.base_quat_xyzw, clip.q)
    return solo, kin, clip, base, quat_to_matrix(clip.base_quat_xyzw), feet


def line(name, value, unit, ref, ref_unit):
    print(f"{name}: {value:,.0f} {unit} (reference: {ref:,.0f} {ref_unit}, ratio {value / ref:.2f})")


def main(argv=None) -> int:
    from dataset_tools.retarget.body_ik import BodyIKConfig, solve_body_ik
    from dataset_tools.retarget.leg_ik import LegIK

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--body-frames", type=int, default=3_000)
    p.add_argument("--reference-frames", type=int, default=300)
    args = p.parse_args(argv)
    solo, kin, clip, base, rot, feet = trot_targets()
    feet_base = np.einsum("tji,tlj->tli", rot, feet - base[:, None])
    ik = LegIK.from_robot(solo)
    reps = -(-args.frames // len(feet_base))
    big = np.tile(feet_base, (reps, 1, 1))[: args.frames]
    ik.solve(big[:100])
    t0 = time.perf_counter()
    res = ik.solve(big)
    fast = args.frames / (time.perf_counter() - t0)
    assert np.abs(res.q[: len(clip.q)] - clip.q).max() < 1e-9
    n_ref = min(args.reference_frames, args.frames)
    t0 = time.perf_counter()
    for k in range(n_ref):
        ik.solve(big[k:k + 1])
    slow = n_ref / (time.perf_counter() - t0)
    line("retarget_analytic_ik", fast, "frames/s", slow, "frames/s per-frame loop")

    n_body = args.body_frames
    idx = np.arange(n_body) % len(feet)  # the clip repeated (its cycles join smoothly)
    cfg = BodyIKConfig()
    t0 = time.perf_counter()
    body = solve_body_ik(kin, feet[idx], base[idx], rot[idx], clip.q[idx], None, cfg)
    warm = n_body / (time.perf_counter() - t0)
    err = np.abs(body.q - clip.q[idx]).max()
    assert err < 0.01, err  # exact targets: what is left is the posture (smoothness) term's pull
    n_cold = min(args.reference_frames, n_body)
    cold_cfg = BodyIKConfig(iterations=20, posture_weight=0.0)
    q0 = np.tile(solo.default_pose, (1, 1))
    t0 = time.perf_counter()
    for k in range(n_cold):
        solve_body_ik(kin, feet[idx[k:k + 1]], base[idx[k:k + 1]], rot[idx[k:k + 1]], q0, None, cold_cfg)
    cold = n_cold / (time.perf_counter() - t0)
    line("retarget_body_ik", warm, "frames/s", cold, "frames/s cold start per frame")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
