"""``smsl-dataset keyframes FILE -o OUT``: keyframe file(s) -> checked expert clip(s)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dataset_tools.files import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "keyframes",
        help="make clips from keyframe files (TOML: gait timing, key poses, base pose)",
        description="Interpolate keyframe files into clips, Pinocchio-checked (stance feet on the ground, "
        "no penetration or skate, joint limits). Format: dataset_tools/keyframes/source.py; examples in motions/sources/.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="keyframe file(s) (.toml)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("-o", "--output", metavar="OUT", help="clip to write (.mcap), for one FILE")
    out.add_argument("--out-dir", metavar="DIR", help="write DIR/<file stem>.mcap for each FILE")
    p.add_argument("--no-link-tf", action="store_true",
                   help="leave the per-link transforms out of /tf (a viewer then needs robot_state_publisher)")
    p.add_argument("--plot-dir", metavar="DIR", help="also write DIR/<file stem>.png (joint and base plot)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools import keyframes

    if args.output is not None:
        if len(args.files) != 1:
            raise InputError(f"-o takes one FILE, got {len(args.files)}: use --out-dir for several")
        stem = Path(args.output).stem
        clip = keyframes.convert_keyframes(args.files[0], args.output, link_tf=not args.no_link_tf)
        if args.plot_dir:
            from dataset_tools.render.plot import plot_clip

            plot_clip(clip, Path(args.plot_dir) / f"{stem}.png")
        _print(Path(args.output), clip)
        return 0
    from dataset_tools.clips.mcap_io import load_clip

    for path in keyframes.build_clips(args.files, args.out_dir, args.plot_dir, link_tf=not args.no_link_tf):
        _print(path, load_clip(path))
    return 0


def _print(path: Path, clip) -> None:
    q = clip.meta.get("quality", {})
    print(
        f"wrote {path} ({clip.num_frames} frames, {clip.duration_s:.2f} s, {clip.skill}, "
        f"base speed {q.get('base_speed_mps', float('nan')):+.2f} m/s, limit margin {q.get('min_limit_margin_rad', float('nan')):.3f} rad)"
    )
