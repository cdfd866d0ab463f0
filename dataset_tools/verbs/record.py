"""``smsl-dataset record -o raw.mcap --source udp://127.0.0.1:PORT``: live capture to a raw-log MCAP."""

from __future__ import annotations

import argparse
import signal
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dataset_tools.logs.udp import DEFAULT_PORT

    p = sub.add_parser("record", help="capture live joint readings (UDP JSON lines) into a raw-log MCAP")
    p.add_argument("-o", "--output", required=True, metavar="RAW.mcap", help="the raw log to write (must not exist)")
    p.add_argument(
        "--source",
        default=f"udp://127.0.0.1:{DEFAULT_PORT}",
        help=f"udp://HOST:PORT to listen on (default udp://127.0.0.1:{DEFAULT_PORT}; no host: loopback)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after this many seconds (default: Ctrl-C/SIGTERM)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools.files import InputError
    from dataset_tools.logs.record import record
    from dataset_tools.logs.udp import LOOPBACK, parse_address

    host, port = parse_address(args.source)
    if args.duration is not None and not args.duration > 0:
        raise InputError("--duration must be positive")
    if host != LOOPBACK:
        print(f"record: listening on {host} (not loopback): anyone on that network can send samples", file=sys.stderr)
    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stderr.isatty()
    shown = {"t": 0.0}

    def status(st):
        if tty:
            print("\r" + st.line(), end="", file=sys.stderr, flush=True)
        elif st.elapsed_s - shown["t"] >= 5.0:
            shown["t"] = st.elapsed_s
            print(st.line(), file=sys.stderr, flush=True)

    def ready(addr):
        print(f"record: listening on udp://{addr[0]}:{addr[1]}, writing {args.output}", file=sys.stderr, flush=True)

    try:
        st = record(
            args.output,
            host,
            port,
            duration_s=args.duration,
            should_stop=lambda: stop["now"],
            status=status,
            on_ready=ready,
        )
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if tty:
        print(file=sys.stderr)
    print(
        f"{args.output}: {st.frames} frames in {st.elapsed_s:.1f} s, {st.drops} dropped, {st.reordered} out of order, "
        f"{st.bad} bad lines" + ("" if st.frames else " (no samples arrived)")
    )
    return 0
