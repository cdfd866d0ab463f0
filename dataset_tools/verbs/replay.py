"""``smsl-dataset replay LOG --udp HOST:PORT [--rate R]``: stream a log in real time as UDP samples."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="stream a log (bag, CSV, NPZ) in real time into the UDP protocol")
    p.add_argument("log", metavar="LOG", help="bag folder, .mcap, .db3, .csv or .npz")
    p.add_argument("--udp", required=True, metavar="HOST:PORT", help="where to send (e.g. 127.0.0.1:9870)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0: real time)")
    p.add_argument("--format", help="input format, when the suffix does not tell (rosbag, csv, npz)")
    p.add_argument("--topic", help="JointState topic of a bag")
    p.add_argument("--fps", type=float, dest="fps_in", metavar="HZ", help="sample rate of a log without a time column")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dataset_tools.logs.replay import replay
    from dataset_tools.logs.sources import read_log
    from dataset_tools.logs.udp import parse_address

    host, port = parse_address(args.udp)
    log = read_log(args.log, args.format, topic=args.topic, fps=args.fps_in)
    bar = tqdm(total=log.num_samples, unit="sample", desc="replay", disable=not sys.stderr.isatty())

    def progress(done, total):
        bar.total = total
        bar.n = done
        if done % 50 == 0 or done == total:
            bar.refresh()

    try:
        sent = replay(log, host, port, rate=args.rate, progress=progress)
    finally:
        bar.close()
    print(f"sent {sent} samples to udp://{host}:{port}")
    return 0
