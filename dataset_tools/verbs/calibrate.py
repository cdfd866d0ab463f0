"""``smsl-dataset calibrate CAM=VIDEO_OR_FOLDER ...``: camera intrinsics and extrinsics from board views.

Each camera's frames come from a video (sampled every ``--every`` frames; the cameras must be
synchronised, with equal frame counts) or a folder of images (views matched across cameras by
file name). Writes an anipose-style ``calibration.toml`` and prints per-camera errors.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dataset_tools.files import InputError
from dataset_tools.verbs._vision_args import grid, named_paths


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate cameras from checkerboard/ChArUco videos or image folders")
    p.add_argument("sources", nargs="+", metavar="CAM=PATH", help="a video or image folder per camera (NAME=PATH or PATH)")
    p.add_argument("--board", choices=("checkerboard", "charuco"), default="checkerboard",
                   help="calibration target (default checkerboard)")
    p.add_argument("--squares", default="10x7", help="squares on the board, COLUMNSxROWS (default 10x7)")
    p.add_argument("--square", type=float, default=0.05, help="square side, m (default 0.05)")
    p.add_argument("--marker", type=float, default=0.0375, help="ChArUco marker side, m (default 0.0375)")
    p.add_argument("--dictionary", default="4x4_50",
                   help="ChArUco marker dictionary: any of OpenCV's predefined ArUco/AprilTag dictionaries, "
                        "e.g. 4x4_1000, 6x6_250, aruco_original, apriltag_36h11 (default 4x4_50)")
    p.add_argument("--board-file", type=Path, default=None,
                   help="take the board from anipose's config.toml ([calibration] section) or a board.toml "
                        "(replaces --board, --squares, --square, --marker, --dictionary)")
    p.add_argument("--board-unit", choices=("mm", "cm", "m"), default="mm",
                   help="length unit of --board-file (default mm, as in anipose's documentation)")
    p.add_argument("--every", type=int, default=1, help="use every N-th video frame (default 1)")
    p.add_argument("--limit", type=int, default=None, help="at most this many frames per camera")
    p.add_argument("--world", choices=("board", "camera"), default="board",
                   help="world frame: the board lying on the floor in --world-view (z up), or the first camera")
    p.add_argument("--world-view", default=None,
                   help="frame key (video: 6-digit frame number, e.g. 000000; images: file name stem) of the floor view; "
                        "default the first view with the board")
    p.add_argument("--allow-outliers", action="store_true", help="warn instead of refusing a camera far worse than the others")
    p.add_argument("--strict", action="store_true",
                   help="a camera that disagrees with the others (camera health) is an error: exit 2, nothing written")
    p.add_argument("-o", "--out", type=Path, default=Path("calibration.toml"), help="output file (default calibration.toml)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools.vision.boards import Board
    from dataset_tools.vision.calibration import CalibrationConfig, calibrate, detect_views
    from dataset_tools.vision.video import FrameSource, check_same_frame_count

    if args.board_file is not None:
        from dataset_tools.vision.board_files import read_board_file

        board = read_board_file(args.board_file, args.board_unit)
    else:
        try:
            board = Board(args.board, grid(args.squares), args.square, args.marker, args.dictionary)
        except ValueError as exc:
            raise InputError(f"--board {args.board} --squares {args.squares}: {exc}") from None
    cams = named_paths(args.sources, "camera source")
    sources = {name: FrameSource(path) for name, path in cams}
    videos = {n: s for n, s in sources.items() if not s.is_folder}
    if len(videos) > 1:
        check_same_frame_count(videos)
    if not args.out.parent.exists():
        raise InputError("output folder does not exist", args.out.parent)
    cfg = CalibrationConfig(world=args.world, allow_outliers=args.allow_outliers, strict=args.strict)
    views = [detect_views(n, s, board, args.every, args.limit, progress=True, min_corners=cfg.min_corners)
             for n, s in sources.items()]
    result = calibrate(views, board, cfg, world_view=args.world_view, log=lambda m: print(m, file=sys.stderr))
    result.cameras.save(args.out)
    print(result.report())
    print(f"wrote {args.out}")
    return 0
