"""``smsl-dataset info FILE``: a clip's summary (robot, frames, duration, fps, skill, source, quality)."""

from __future__ import annotations

import argparse
import json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="summarise a clip (robot, length, skill, provenance, quality)")
    p.add_argument("file", metavar="FILE", help="clip file (.mcap)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools import load_clip
    from dataset_tools.clips.summary import clip_summary, format_summary

    summary = clip_summary(load_clip(args.file))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary, args.file))
    return 0
