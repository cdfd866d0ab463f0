"""``smsl-dataset plot FILE -o out.png``: joint angles and base roll/pitch over time."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="plot a clip's joint angles and base roll/pitch to an image")
    p.add_argument("file", metavar="FILE", help="clip file (.mcap)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="image to write (.png, .svg, .pdf)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools import load_clip
    from dataset_tools.render.plot import plot_clip  # matplotlib is imported only here

    out = plot_clip(load_clip(args.file), args.output)
    print(f"wrote {out}")
    return 0
