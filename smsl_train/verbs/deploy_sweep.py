"""``smsl-train deploy-sweep``: survival and velocity tracking of an exported policy driven by the
deploy runtime through UDP against sim-robot, for each latency and noise level."""

from __future__ import annotations

import argparse


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of numbers") from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    from smsl_train.deploy.sweep import DEFAULT_SCHEDULE, LATENCIES_MS, NOISE_LEVELS

    p = sub.add_parser("deploy-sweep", help="sim-to-sim: survival and tracking against latency and sensor noise")
    p.add_argument("policy", help="policy.onnx written by smsl-train export")
    p.add_argument("--latency-ms", type=_floats, default=list(LATENCIES_MS), help="e.g. 0,10,20,40")
    p.add_argument("--noise", default=",".join(NOISE_LEVELS), help=f"levels among {', '.join(NOISE_LEVELS)}")
    p.add_argument("--schedule", default=DEFAULT_SCHEDULE, help="skill:velocity:seconds segments")
    p.add_argument("--seeds", type=int, default=1,
                   help="noise seeds per condition with sensor noise (0, 1, ...; a condition without noise runs once: "
                        "it is deterministic); more than 1 adds the share of runs that lived per condition")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from dataset_tools.files import InputError, write_text_atomic
    from smsl_train.deploy.sweep import NOISE_LEVELS, survival_by_condition, sweep

    noises = [n.strip() for n in args.noise.split(",")]
    for n in noises:
        if n not in NOISE_LEVELS:
            raise InputError(f"--noise '{n}': unknown level (known: {', '.join(NOISE_LEVELS)})")
    for lat in args.latency_ms:
        if not 0 <= lat <= 40:
            raise InputError(f"--latency-ms {lat:g}: must lie in 0-40 ms")
    if args.seeds < 1:
        raise InputError(f"--seeds {args.seeds}: needs at least 1")
    print("latency  noise    seed     survived  alive  tracking")
    results = sweep(args.policy, args.latency_ms, noises, args.schedule, report=lambda r: print(r.row(), flush=True),
                    seeds=args.seeds)
    if args.seeds > 1:
        print("per condition:")
        for line in survival_by_condition(results):
            print(line)
    if args.out:
        write_text_atomic(args.out, json.dumps([dataclasses.asdict(r) for r in results], indent=1))
    return 0
