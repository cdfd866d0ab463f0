"""``smsl-train export``: the actor as TorchScript and ONNX with metadata, checked against torch."""

from __future__ import annotations

import argparse

TOLERANCE = 1e-5  # max |action difference| between the exported models and the actor in Python


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export the actor to TorchScript + ONNX (+ JSON metadata)")
    p.add_argument("run", help="run folder")
    p.add_argument("--checkpoint", default=None, help="model_*.pt (default: the newest)")
    p.add_argument("--out", default=None, help="output folder (default <run>/exported)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from smsl_train.trainer.export import export_run

    out, diffs = export_run(args.run, args.checkpoint, args.out)
    print(f"export: wrote {out}/policy.pt, policy.onnx, policy.json; "
          f"max |action diff| vs torch: TorchScript {diffs['torchscript_max_abs_diff']:.2e}, "
          f"ONNX Runtime {diffs['onnx_max_abs_diff']:.2e}")
    if max(diffs.values()) > TOLERANCE:
        print(f"export: error: exported actions differ from the actor by more than {TOLERANCE}")
        return 1
    return 0
