"""Example: the real Labrador motion capture -> a Solo8 quadruped clip with the retargeting pipeline.

The data (../shared/data/labrador_mocap: 2 s of optical motion capture of a Labrador standing, then
walking off; BVH, 120 fps, Y-up, centimetres, 61 joints with 6 channels each; MIT licence,
Tencent-RoboticsX lifelike-agility-and-play) is read where it lies, never copied.
``labrador_solo8.toml`` beside this script maps the dog's joints to the Solo8's roles.

    python examples/labrador_to_solo8.py [--bvh PATH] [-o labrador_solo8.mcap] [--plot labrador.png]

The same conversion from the command line:

    smsl-dataset convert ../shared/data/labrador_mocap/dog_quad_walkrun_007_first240.bvh \\
        --mapping examples/labrador_solo8.toml --skill quadruped --licence MIT -o labrador_solo8.mcap

The pipeline's defaults ("auto") suit this source, and why: the Solo8's legs are planar and its
body is about half a Labrador's size (scale from the hip height), so the dog's sideways paw
offsets are dropped (lateral "plane" for legs without a sideways joint) and the Pinocchio
whole-body IK moves the base a little to keep every stance paw planted (ik "body" whenever stance
feet are locked); the analytic planar-leg IK alone leaves 5.3 cm/s of stance skate here.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# ../shared beside the repository (SMSL_SHARED_DIR overrides, as for the tests).
SHARED = Path(os.environ.get("SMSL_SHARED_DIR", HERE.parent.parent / "shared"))
DEFAULT_BVH = SHARED / "data" / "labrador_mocap" / "dog_quad_walkrun_007_first240.bvh"


def convert(bvh: Path, out: Path):
    """Retarget the BVH to ``out``; returns the ``retarget.motion_to_clip.MotionResult``."""
    from dataset_tools.retarget.motion_to_clip import MotionOptions, convert_motion

    opts = MotionOptions(
        mapping=HERE / "labrador_solo8.toml",
        skill="quadruped",  # the training env's label for four-legged skills
        licence="MIT",  # the source data's licence (LICENSE.txt beside it)
    )
    return convert_motion(bvh, out, opts, "bvh")


def main(argv=None) -> int:
    from dataset_tools.retarget.metrics import format_metrics

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bvh", type=Path, default=DEFAULT_BVH)
    p.add_argument("-o", "--output", type=Path, default=Path("labrador_solo8.mcap"))
    p.add_argument("--plot", type=Path, help="also write the joint/base plot of the clip (PNG)")
    args = p.parse_args(argv)
    if not args.bvh.exists():
        print(f"{args.bvh}: not found (the Labrador data lives in ../shared/data/labrador_mocap)", file=sys.stderr)
        return 2
    result = convert(args.bvh, args.output)
    clip, report = result.clips[0], result.reports[0]
    print(f"wrote {args.output}: {clip.num_frames} frames, {clip.duration_s:.2f} s, validate: "
          f"{'passes' if report.count('error') == 0 else 'errors'}")
    print(format_metrics(result.quality[0].metrics))
    if args.plot:
        from dataset_tools.render.plot import plot_clip

        plot_clip(clip, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
