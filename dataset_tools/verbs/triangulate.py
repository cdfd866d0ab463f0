"""``smsl-dataset triangulate --calibration calibration.toml CAM=KEYPOINTS ...``: 3D keypoints.

Reads each camera's 2D keypoints (plain CSV, DeepLabCut CSV/H5, SLEAP analysis HDF5), matches
them to the calibrated cameras by name, triangulates (confidence-weighted DLT, RANSAC over
cameras, reprojection gate), optionally filters, and writes a ``KeypointSeq`` (.npz).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dataset_tools.files import InputError
from dataset_tools.verbs._vision_args import named_paths


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("triangulate", help="2D keypoints from calibrated cameras -> 3D keypoint sequence (.npz)")
    p.add_argument("views", nargs="+", metavar="CAM=FILE", help="keypoint file per camera (NAME=FILE; name as in the calibration)")
    p.add_argument("-c", "--calibration", type=Path, required=True, help="calibration.toml")
    p.add_argument("--fps", type=float, default=None, help="frame rate for files that do not carry one")
    p.add_argument("--fps-from", type=Path, default=None, metavar="VIDEO", help="take the frame rate from this video")
    p.add_argument("--threshold", type=float, default=0.0, help="drop 2D points with likelihood/confidence below this")
    p.add_argument("--gate-px", type=float, default=8.0, help="reprojection error above which a view is an outlier (px)")
    p.add_argument("--median", type=int, default=1, help="running median over N frames (odd; 1 = off)")
    p.add_argument("--max-speed", type=float, default=None, help="drop jumps faster than this (m/s)")
    p.add_argument("--strict", action="store_true",
                   help="a camera that disagrees with the others is an error (exit 2, nothing written), not a warning")
    p.add_argument("-o", "--out", type=Path, default=Path("keypoints3d.npz"), help="output (default keypoints3d.npz)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dataset_tools.vision.cameras import read_calibration
    from dataset_tools.vision.keypoint_files import read_keypoints
    from dataset_tools.vision.triangulation import TriangulationConfig, jump_filter, median_filter, triangulate

    cams = read_calibration(args.calibration)
    fps = args.fps
    if fps is None and args.fps_from is not None:
        from dataset_tools.vision.video import FrameSource

        fps = FrameSource(args.fps_from).fps()
        if fps is None:
            raise InputError("no frame rate in the video", args.fps_from)
    if not args.out.parent.exists():
        raise InputError("output folder does not exist", args.out.parent)
    views = [read_keypoints(path, fps=fps, threshold=args.threshold, camera=name)
             for name, path in named_paths(args.views, "keypoint file")]
    result = triangulate(cams, views, TriangulationConfig(gate_px=args.gate_px))
    if args.strict and result.warnings:
        raise InputError(f"{args.calibration}: " + " | ".join(result.warnings) + " (--strict)")
    seq = result.keypoints
    if args.median > 1:
        seq = median_filter(seq, args.median)
    if args.max_speed is not None:
        seq = jump_filter(seq, args.max_speed)
    seq.save(args.out)
    have = np.isfinite(seq.positions).all(axis=-1)
    print(f"{seq.num_frames} frames, {len(seq.names)} keypoints, world: {cams.world}")
    for j, name in enumerate(seq.names):
        err = result.error_px[:, j]
        med = np.nanmedian(err) if np.isfinite(err).any() else float("nan")
        print(f"  {name:16s} triangulated in {100 * have[:, j].mean():5.1f}% of frames, median reprojection {med:.2f} px")
    from dataset_tools.vision.camera_health import health_table

    print("\n".join(health_table(result.health)))
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {args.out}")
    return 0
