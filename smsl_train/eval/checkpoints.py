"""``smsl-train eval RUN --last N``: evaluate a run's N newest checkpoints and compare them.

One checkpoint's figures are a snapshot: in one 1-hour run the checkpoint of iteration 1,500
rose after the quadruped -> biped switch 24 times in 100, the one of iteration 1,781 74 times
(docs/experiments/grace-penalty.md). The spread over the late checkpoints says how much of a figure is the policy
and how much the moment it was saved.

Layout of the output folder (default ``<run>/eval/last_<N>``):
  model_<it>/                       each checkpoint's report (report.md, report.json, figures/)
  checkpoints.md, checkpoints.json  per metric: each checkpoint's value, and mean, std, min, max
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from dataset_tools.files import InputError, write_text_atomic
from smsl_train.eval.ablation import aggregate, summary_metrics
from smsl_train.eval.config import EvalConfig
from smsl_train.trainer.runner import newest_checkpoints


@dataclass
class CheckpointComparison:
    folder: Path
    markdown: Path
    json: Path
    reports: list[Path]


def compare_reports(reports: Sequence[dict], labels: Sequence[str]) -> dict:
    """Per metric of :func:`summary_metrics`: each report's value (None where it has none) and
    the aggregate (mean, sample std, min, max, n) over the reports that have it."""
    per_report = [summary_metrics(r) for r in reports]
    metrics = {}
    for key in sorted(set().union(*per_report)):
        values = [m.get(key) for m in per_report]
        present = [v for v in values if v is not None]
        metrics[key] = {"values": values, **aggregate(present)}
    return {"checkpoints": list(labels), "metrics": metrics}


def evaluate_newest_checkpoints(run_dir: str | Path, n: int, cfg: EvalConfig | None = None,
                                out_dir: str | Path | None = None,
                                motion_paths: Sequence[str | Path] | None = None,
                                progress: bool = True) -> CheckpointComparison:
    """Evaluate the ``n`` newest checkpoints of ``run_dir`` and write the comparison."""
    from smsl_train.eval.evaluate import evaluate_checkpoint

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("--last needs a run folder", run_dir)
    checkpoints = newest_checkpoints(run_dir, n)
    out = Path(out_dir) if out_dir is not None else run_dir / "eval" / f"last_{n}"
    reports, paths = [], []
    for k, checkpoint in enumerate(checkpoints, 1):
        if progress:
            print(f"eval [{k}/{len(checkpoints)}] {checkpoint.name}", flush=True)
        report = evaluate_checkpoint(checkpoint, out / checkpoint.stem, cfg, motion_paths=motion_paths,
                                     progress=progress)
        paths.append(report.json)
        reports.append(json.loads(report.json.read_text()))
    labels = [c.stem for c in checkpoints]
    data = {"run": str(run_dir), **compare_reports(reports, labels),
            "iterations": [r["info"]["iteration"] for r in reports]}
    json_path, md_path = out / "checkpoints.json", out / "checkpoints.md"
    write_text_atomic(json_path, json.dumps(data, indent=1))
    write_text_atomic(md_path, _markdown(data, paths, out))
    return CheckpointComparison(out, md_path, json_path, paths)


def _markdown(data: dict, reports: Sequence[Path], out: Path) -> str:
    labels = data["checkpoints"]
    md = [f"# The {len(labels)} newest checkpoints of {data['run']}", "",
          "Each column is one checkpoint's `smsl-train eval` report; the last columns are the mean, sample std, "
          "min and max over the checkpoints with a value (n/a: none, e.g. DTW when no agent lived through the "
          "window; an upright share where no agent had the biped command).", ""]
    header = ["metric", *labels, "mean", "std", "min", "max"]
    md += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, m in data["metrics"].items():
        cells = ["n/a" if v is None else f"{v:.3g}" for v in m["values"]]
        md.append("| " + " | ".join([f"`{key}`", *cells, f"{m['mean']:.3g}", f"{m['std']:.2g}", f"{m['min']:.3g}",
                                     f"{m['max']:.3g}"]) + " |")
    md += ["", "## Reports", ""]
    md += [f"- [{p.parent.name}]({os.path.relpath(p.with_suffix('.md'), out)})" for p in reports]
    md.append("")
    return "\n".join(md)
