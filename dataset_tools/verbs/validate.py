"""``smsl-dataset validate FILE...``: check clips; exit 0 clean, 1 error findings, 2 unusable."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check clip files (container, layout, metadata, data plausibility)")
    p.add_argument("files", nargs="+", metavar="FILE", help="clip files (.mcap)")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.add_argument("--strict", action="store_true", help="treat warnings as errors")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dataset_tools.clips.validate import exit_code, format_report, validate_file

    quiet = len(args.files) < 2 or not sys.stderr.isatty()
    reports = [validate_file(path) for path in tqdm(args.files, desc="validate", unit="file", disable=quiet)]
    if args.strict:
        reports = [r.strict() for r in reports]
    if args.json:
        print(json.dumps([r.to_dict() for r in reports], indent=2))
    else:
        print("\n".join(format_report(r) for r in reports))
    return exit_code(reports)
