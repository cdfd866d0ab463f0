"""Package a finished training run as the shipped policy folder (what ``make policy`` runs after training).

    python tools/ship_policy.py RUN OUT [--agents 500] [--command "..."]

OUT (replaced) holds what ``smsl-train play OUT``, ``eval OUT`` and ``export OUT`` read, and what a
reader of the README sees:

  model_<it>.pt       the run's last checkpoint without its replay and STA buffers (only resuming
                      needs them; they are 9/10 of the file)
  config.json         the run's config; its clips named relative to OUT and by content hash
  exported/           TorchScript + ONNX + metadata (``smsl-train export``), checked against torch
  report/             ``smsl-train eval`` on flat ground with ``--agents`` per skill pair
  check/report.json   a 16-agent evaluation that the tests repeat (smsl_train.policy_folder)
  solo8_smsl.gif/.mp4 trot forward -> biped -> trot backward
  shipped.json        how it was made: command, seed, iterations, machine, training time, date
  README.md           the same for people, with the survival table
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from dataset_tools.files import InputError, write_text_atomic  # noqa: E402
from smsl_train.policy_folder import CHECK_AGENTS, check_config, command_overrides, cpu_name  # noqa: E402

# The video: the three skills of the README's tour, at the commands the acceptance names
# (trot +0.3 m/s, the biped walking backward, trot -0.2 m/s).
SCHEDULE = "quadruped:0.3:4,biped:0.2:5,quadruped:-0.2:4"
TRAINING_LOG_EVERY = 10  # iterations between the points of the report's training curves kept in report.json


def training_seconds(run_dir: Path) -> float | None:
    """Wall time of the run from its first to its last checkpoint file (model_0.pt is written at the start)."""
    from smsl_train.trainer.runner import newest_checkpoints

    files = newest_checkpoints(run_dir, 10**6)
    if len(files) < 2:
        return None
    return files[-1].stat().st_mtime - files[0].stat().st_mtime


def trained_iterations(checkpoint: Path) -> int:
    """Updates behind a checkpoint: rsl-rl numbers them from 0 and saves the last as model_<n - 1>.pt."""
    from smsl_train.trainer.checkpoint_file import read_checkpoint

    return int(read_checkpoint(checkpoint)["iter"]) + 1


def survival_table(report: dict) -> str:
    flat = next(s for s in report["survival"] if s["terrain"] == "flat")
    names = flat["rows_first_skill"]
    lines = ["| first skill \\ second skill | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for name, row in zip(names, flat["rate"], strict=True):
        lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in row) + " |")
    return "\n".join(lines)


def package(run_dir: Path, out: Path, agents: int, command: str) -> Path:
    from smsl_train.eval.config import EvalConfig
    from smsl_train.eval.evaluate import evaluate_checkpoint
    from smsl_train.trainer.checkpoint_file import write_weights_checkpoint
    from smsl_train.trainer.export import export_run
    from smsl_train.trainer.run_folder import read_run_config, read_run_world_size, write_run_config
    from smsl_train.trainer.runner import latest_checkpoint

    checkpoint = latest_checkpoint(run_dir)
    cfg, clips = read_run_config(run_dir)
    tmp = out.with_name(f".{out.name}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shipped = write_weights_checkpoint(checkpoint, tmp / checkpoint.name)
    write_run_config(tmp, cfg, clips, world_size=read_run_world_size(run_dir))
    print(f"ship: {shipped.name} ({shipped.stat().st_size / 1e6:.1f} MB) and config.json", flush=True)
    _, diffs = export_run(tmp, shipped, tmp / "exported")
    print(f"ship: exported, max |action diff| vs torch {max(diffs.values()):.1e}", flush=True)
    # The report reads the training curves from the run's event file, so it evaluates the run's
    # checkpoint (the same actor weights as the shipped one).
    report = evaluate_checkpoint(checkpoint, tmp / "report",
                                 dataclasses.replace(EvalConfig(), agents=agents, terrains=("flat",)))
    thin_training_logs(report.json)
    check = evaluate_checkpoint(tmp, tmp / "check", check_config(), progress=False)
    (check.folder / "report.md").unlink(missing_ok=True)  # the check's numbers are for the test only
    shutil.rmtree(check.folder / "figures", ignore_errors=True)
    _render(tmp)
    facts = {
        "command": command, "run": str(run_dir), "checkpoint": shipped.name, "preset": cfg.name,
        "seed": cfg.seed, "iterations": trained_iterations(shipped), "num_envs": cfg.env.num_envs,
        "training_seconds": training_seconds(run_dir), "cpu": cpu_name(), "cores": os.cpu_count(),
        "python": platform.python_version(), "date_utc": time.strftime("%Y-%m-%d", time.gmtime()),
        "report_agents_per_pair": agents, "check_agents_per_pair": CHECK_AGENTS, "video_schedule": SCHEDULE,
    }
    write_text_atomic(tmp / "shipped.json", json.dumps(facts, indent=1))
    write_text_atomic(tmp / "README.md", readme(facts, json.loads(report.json.read_text())))
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"ship: wrote {out} ({size / 1e6:.1f} MB)")
    return out


def thin_training_logs(report_json: Path, every: int = TRAINING_LOG_EVERY) -> None:
    """Keep every ``every``-th iteration of the report's training curves (and the last): all 1,700
    iterations of every scalar are 2/3 of the folder's size, and the report's figure of the
    curves, drawn from all of them, stays."""
    data = json.loads(report_json.read_text())
    for curve in data.get("training_logs", {}).values():
        keep = sorted(set(range(0, len(curve["iterations"]), every)) | {len(curve["iterations"]) - 1})
        curve["iterations"] = [curve["iterations"][k] for k in keep if k >= 0]
        curve["values"] = [curve["values"][k] for k in keep if k >= 0]
    data["training_logs_every"] = every
    write_text_atomic(report_json, json.dumps(data, indent=1, allow_nan=False))


def _render(folder: Path) -> None:
    from smsl_train.cli import main as train_cli

    # Sizes that keep the folder at a few MB: the GIF at 240 x 180 and 16.7 frames/s, the MP4 at 320 x 240.
    for name, extra in (("solo8_smsl.gif", ["--width", "240", "--height", "180", "--every", "3"]),
                        ("solo8_smsl.mp4", ["--width", "320", "--height", "240"])):
        if train_cli(["play", str(folder), "--out", str(folder / name), "--schedule", SCHEDULE, *extra]) != 0:
            raise RuntimeError(f"rendering {name} failed")


def readme(facts: dict, report: dict) -> str:
    flat = next(s for s in report["survival"] if s["terrain"] == "flat")
    minutes = "unknown" if facts["training_seconds"] is None else f"{facts['training_seconds'] / 60:.0f} min"
    sets_note = ", with the command's `--set` values," if command_overrides(facts["command"]) else ""
    velocity = flat["velocity_abs_error_mps"]
    return "\n".join([
        "# solo8_smsl: the shipped policy",
        "",
        "![trot forward, biped, trot backward](solo8_smsl.gif)",
        "",
        f"The `{facts['preset']}` preset{sets_note} trained for {facts['iterations']:,} iterations "
        f"({facts['num_envs']:,} environments, seed {facts['seed']}) on {facts['cores']} cores of "
        f"{facts['cpu']} in {minutes}, {facts['date_utc']}. Retrain it with `make policy`:",
        "",
        "```bash",
        facts["command"] or "smsl-train train --preset smsl --size cpu --seed 0",
        "```",
        "",
        f"Survival on flat ground, {flat['agents_per_pair']} agents per ordered skill pair (the command "
        "switches at step 500 of 1,000; full report in [report/report.md](report/report.md)):",
        "",
        survival_table(report),
        "",
        "Mean velocity error: " + ", ".join(f"{k} {v:.3f} m/s" for k, v in velocity.items()) + ".",
        "",
        "Use it: `smsl-train play policies/solo8_smsl --out video.mp4`, "
        "`smsl-train eval policies/solo8_smsl`, or the exported files in `exported/` "
        "(ONNX, TorchScript, `policy.json`: docs/deploy.md).",
        "",
    ])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="the finished training run folder")
    parser.add_argument("out", type=Path, help="the policy folder to write (replaced)")
    parser.add_argument("--agents", type=int, default=500, help="agents per skill pair of the report (default 500)")
    parser.add_argument("--command", default="", help="the training command, recorded in shipped.json")
    args = parser.parse_args(argv)
    try:
        package(args.run, args.out, args.agents, args.command)
    except InputError as exc:
        print(f"ship_policy: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
