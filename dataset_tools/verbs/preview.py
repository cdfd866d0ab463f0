"""``smsl-dataset preview CLIP -o out.mp4|out.gif|out.png``: render a clip with MuJoCo offscreen."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "preview",
        help="render a clip to MP4, GIF or a PNG strip (MuJoCo offscreen, kinematic playback)",
        description="Kinematic playback of a clip in the robot's MuJoCo model (floor, shadows): base turned "
        "by the clip's quaternion, lowest foot on the floor. Set MUJOCO_GL=egl to render on the CPU.",
    )
    p.add_argument("file", metavar="CLIP", help="clip file (.mcap)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="video (.mp4, .gif) or frame strip (.png)")
    p.add_argument("--width", type=int, default=320, help="frame width, px (default 320)")
    p.add_argument("--height", type=int, default=240, help="frame height, px (default 240)")
    p.add_argument("--fps", type=float, help="frames per second to keep (default: all for MP4, 25 for GIF)")
    p.add_argument("--start", type=float, default=0.0, metavar="S", help="first second to render")
    p.add_argument("--end", type=float, metavar="S", help="last second to render (default: the clip's end)")
    p.add_argument("--times", type=float, nargs="+", metavar="S", help="PNG strip: clip times of the frames")
    p.add_argument("--no-shadows", action="store_true", help="faster frames without shadows and reflections")
    p.add_argument("--azimuth", type=float, default=120.0, help="camera azimuth, deg (default 120)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools import load_clip
    from dataset_tools.files import InputError
    from dataset_tools.render.preview import PreviewConfig, render_clip

    if args.width < 16 or args.height < 16:
        raise InputError(f"frame size {args.width}x{args.height} is too small (>= 16 px)")
    cfg = PreviewConfig(width=args.width, height=args.height, shadows=not args.no_shadows, azimuth=args.azimuth)
    out = render_clip(
        load_clip(args.file), args.output, cfg, fps=args.fps, start_s=args.start, end_s=args.end, strip_times=args.times
    )
    print(f"wrote {out}")
    return 0
