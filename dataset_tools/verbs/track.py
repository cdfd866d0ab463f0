"""``smsl-dataset track VIDEO``: 2D keypoints from ArUco markers on the robot (no learned weights).

Writes a plain keypoint CSV (``frame,time_s,NAME_x,NAME_y,NAME_confidence,...``) that
``smsl-dataset triangulate`` reads. Markers: a map file (``dictionary``, ``[markers] NAME = id``,
optional ``[colours] NAME = { low = [h, s, v], high = [h, s, v] }``) or the render rig's Solo8 layout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dataset_tools.files import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="track ArUco (and coloured) markers in a video -> 2D keypoints CSV")
    p.add_argument("video", type=Path, help="video file (or folder of images)")
    p.add_argument("--markers", type=Path, default=None, help="marker map TOML (default: the rig's Solo8 layout)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the video's)")
    p.add_argument("--camera", default=None, help="camera name stored with the keypoints (default: video file stem)")
    p.add_argument("-o", "--out", type=Path, default=None, help="output CSV (default VIDEO.keypoints.csv)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dataset_tools.vision.keypoint_files import write_plain_csv
    from dataset_tools.vision.markers import MarkerMap, track_video

    marker_map = MarkerMap.load(args.markers) if args.markers else MarkerMap.solo8_rig()
    out = args.out or args.video.with_name(args.video.stem + ".keypoints.csv")
    if not out.parent.exists():
        raise InputError("output folder does not exist", out.parent)
    kp = track_video(args.video, marker_map, fps=args.fps, camera=args.camera)
    seen = (kp.confidence > 0).mean(axis=0)
    if not np.any(seen):
        raise InputError(f"no marker of the map ({', '.join(kp.names)}) found in any frame "
                         f"(dictionary {marker_map.dictionary}; wrong map or markers too small?)", args.video)
    write_plain_csv(kp, out)
    print(f"{kp.num_frames} frames at {kp.provenance['fps']:g} fps, camera '{kp.camera}'")
    for name, frac in zip(kp.names, seen, strict=True):
        print(f"  {name:16s} found in {100 * frac:5.1f}% of frames")
    print(f"wrote {out}")
    return 0
