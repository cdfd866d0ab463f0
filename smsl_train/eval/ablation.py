"""``smsl-train experiment ablation`` (paper section 5.3, Figure 8a): train each preset (smsl,
no-sta, no-acsm and the amp baseline) over several seeds, evaluate every run, and compare.

Layout of the output folder:
  <preset>/seed_<s>/            the run folder (config.json, checkpoints, TensorBoard, train.log)
  <preset>/seed_<s>/eval/       its evaluation report (report.md, report.json, figures/)
  ablation.md, ablation.json    the comparison: mean, std (sample, n - 1), min, max and n per metric
  figures/                      training curves (mean +- std over seeds) and survival per preset
  logs/                         each job's console output, when the jobs ran in parallel processes

The preset x seed jobs are independent: they run one after the other, in parallel process slots
or on Slurm (fanout.py); a job that fails is listed by name in the comparison, the others go on.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dataset_tools.files import write_text_atomic
from smsl_train.eval.config import EvalConfig
from smsl_train.eval.fanout import Job, JobFailed, Launcher, run_jobs

# A short default that fits a 2-core CPU in minutes (the paper trains 10,000+ iterations).
ABLATION_EVAL = EvalConfig(agents=32, dtw_agents=16, tsne_agents=0)


@dataclass(frozen=True)
class AblationConfig:
    presets: tuple[str, ...] = ("smsl", "no-sta", "no-acsm", "amp")
    seeds: tuple[int, ...] = (0, 1)
    iterations: int = 10
    num_envs: int = 256
    size: str = "cpu"
    eval: EvalConfig = field(default_factory=lambda: ABLATION_EVAL)


CURVE_TAGS = ("Train/mean_reward", "Train/mean_episode_length", "/reward/style", "/reward/goal")


def summary_metrics(report: dict) -> dict[str, float]:
    """The comparable numbers of one run's report.json (None/NaN entries left out)."""
    import numpy as np

    m: dict[str, float] = {}
    for s in report["survival"]:
        m[f"survival/{s['terrain']}/mean"] = s["mean_rate"]
        names = s["rows_first_skill"]
        upright = s.get("upright_share_first_second_half")  # absent in older reports
        for a, first in enumerate(names):
            for b, second in enumerate(names):
                m[f"survival/{s['terrain']}/{first}->{second}"] = s["rate"][a][b]
                if upright is not None:  # the upright share of the pair's second half (None: nobody alive)
                    m[f"upright/{s['terrain']}/{first}->{second}"] = upright[a][b][1]
        for skill, v in s["velocity_abs_error_mps"].items():
            m[f"velocity_error/{s['terrain']}/{skill}"] = v
        for skill, fit in s.get("velocity_fit", {}).items():  # absent in older reports
            m[f"velocity_gain/{s['terrain']}/{skill}"] = fit["gain"]
            m[f"velocity_offset/{s['terrain']}/{skill}"] = fit["offset_mps"]
        for skill, g in s.get("gait", {}).items():
            m[f"gait/{s['terrain']}/{skill}/upright_fraction"] = g["upright_fraction"]
            m[f"gait/{s['terrain']}/{skill}/phase_switches_per_s"] = g["phase_switches_per_s"]
            m.update(_foot_and_pattern_metrics(f"gait/{s['terrain']}/{skill}", g))
    for cond, per_cmd in report["dtw_own_clip"].items():
        for cmd, v in per_cmd.items():
            m[f"dtw/{cond}/{cmd.split(' (')[-1].rstrip(')')}"] = v
    for ro in report.get("command_rollouts", []):
        for c in ro["commands"]:
            clip = c["name"].split(" (")[-1].rstrip(")")
            m[f"velocity/{ro['condition']}/{clip}"] = c["velocity_mean_mps"]
            m[f"alive/{ro['condition']}/{clip}"] = c["survived"] / ro["agents_per_command"]
    for sweep in report.get("velocity_sweep", []):
        m[f"velocity_sweep_gain/{sweep['skill']}"] = sweep["gain"]
        m[f"velocity_sweep_offset/{sweep['skill']}"] = sweep["offset_mps"]
    for cond, c in report["correspondence"].items():
        if c["correct"] is not None:
            m[f"correspondence/{cond}/matched_fraction"] = float(np.mean(c["correct"]))
        m[f"correspondence/{cond}/one_to_one"] = float(c["one_to_one"])
    logs = report["training_logs"]
    for tag in CURVE_TAGS:
        if tag in logs and logs[tag]["values"]:
            m[f"train/final{tag.replace('Train/', '/').replace('/reward/', '/reward_')}"] = logs[tag]["values"][-1]
    return {k: float(v) for k, v in m.items() if v is not None and np.isfinite(v)}


def _foot_and_pattern_metrics(prefix: str, gait: dict) -> dict[str, float]:
    """Per foot: duty factor and touchdowns per second, with the fastest foot's (a cadence goal
    holds for every foot); per gait pattern: its share of the steps, and the patterns' total (for
    the quadruped the diagonal pairs' share). Reports written before these fields have none."""
    m: dict[str, float] = {}
    for source, name, total_name, total in (("duty_factor", "duty", None, None),
                                           ("touchdowns_per_s", "touchdowns_per_s", "max", max),
                                           ("pattern_fraction", "pattern", "total", sum)):
        values = gait.get(source, {})
        m.update({f"{prefix}/{name}/{key}": v for key, v in values.items()})
        counted = [v for v in values.values() if v is not None]
        if total is not None and counted:
            m[f"{prefix}/{name}/{total_name}"] = total(counted)
    return m


def aggregate(values: Sequence[float]) -> dict[str, float]:
    import numpy as np

    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0, "min": float(v.min()),
            "max": float(v.max()), "n": int(len(v))}


@dataclass
class AblationPaths:
    folder: Path
    markdown: Path
    json: Path
    figures: dict[str, Path]
    runs: dict[str, list[Path]]
    failed: dict[str, str] = field(default_factory=dict)  # job name -> why it failed (one line)


def run_ablation(cfg: AblationConfig, motion_paths: Sequence[str | Path], out_dir: str | Path,
                 progress: bool = True, launcher: Launcher | None = None) -> AblationPaths:
    """Train and evaluate every preset x seed (with ``launcher``: in parallel or on Slurm), then
    write the comparison of the jobs that finished."""
    from smsl_train.trainer.runner import load_motions

    launcher = launcher or Launcher()
    out = Path(out_dir)
    load_motions(motion_paths)  # unreadable clips: one line before any job starts
    in_process = launcher.kind == "local" and launcher.parallel == 1
    jobs = [Job(job_name(name, seed), train_and_evaluate,
                (cfg, name, seed, [str(p) for p in motion_paths], str(out), progress and in_process))
            for name in cfg.presets for seed in cfg.seeds]
    total = len(jobs)
    finished = []
    t_start = time.perf_counter()

    def on_done(name: str, result: object) -> None:
        finished.append(name)
        k = len(finished)
        elapsed = time.perf_counter() - t_start
        state = f"failed: {result.reason}" if isinstance(result, JobFailed) else "done"
        print(f"ablation [{k}/{total}] {name}: {state}, {elapsed:.0f} s elapsed, about "
              f"{elapsed / k * (total - k) / (1 if in_process else launcher.parallel):.0f} s left", flush=True)

    if not in_process:
        print(f"ablation: {total} jobs, {launcher.parallel} at a time ({launcher.kind}"
              f"{'' if launcher.kind == 'local' else ', ' + launcher.cluster})", flush=True)
    results = run_jobs(jobs, launcher, out, on_done)
    runs: dict[str, list[Path]] = {}
    reports: dict[str, list[dict]] = {}
    failed: dict[str, str] = {}
    for name in cfg.presets:
        for seed in cfg.seeds:
            result = results[job_name(name, seed)]
            if isinstance(result, JobFailed):
                failed[result.name] = result.reason
                continue
            runs.setdefault(name, []).append(out / name / f"seed_{seed}")
            reports.setdefault(name, []).append(result)
    return write_comparison(cfg, reports, runs, out, failed)


def job_name(preset_name: str, seed: int) -> str:
    return f"{preset_name} seed {seed}"


def train_and_evaluate(cfg: AblationConfig, name: str, seed: int, motion_paths: Sequence[str], out_dir: str,
                       progress: bool = False) -> dict:
    """One job: train preset ``name`` with ``seed`` into ``<out>/<name>/seed_<seed>``, evaluate
    it; returns the evaluation's report.json contents."""
    from smsl_train.eval.evaluate import evaluate_checkpoint
    from smsl_train.trainer.config import preset
    from smsl_train.trainer.runner import build_runner, load_motions, train

    run_dir = Path(out_dir) / name / f"seed_{seed}"
    if run_dir.exists():
        shutil.rmtree(run_dir)  # a run of an earlier ablation in this folder: start it anew
    print(f"ablation {job_name(name, seed)}: train {cfg.iterations} iterations ({cfg.num_envs} envs) -> {run_dir}",
          flush=True)
    train_cfg = preset(name, cfg.size, seed=seed)
    train_cfg = dataclasses.replace(train_cfg, env=dataclasses.replace(train_cfg.env, num_envs=cfg.num_envs),
                                    save_interval=max(cfg.iterations, 1))
    runner = build_runner(train_cfg, load_motions(motion_paths), log_dir=run_dir, motion_paths=motion_paths)
    train(runner, cfg.iterations, progress=progress)
    print(f"ablation {job_name(name, seed)}: evaluate", flush=True)
    paths = evaluate_checkpoint(run_dir, run_dir / "eval", cfg.eval, progress=progress)
    return json.loads(paths.json.read_text())


def write_comparison(cfg: AblationConfig, reports: dict[str, list[dict]], runs: dict[str, list[Path]],
                     out: Path, failed: dict[str, str] | None = None) -> AblationPaths:
    from smsl_train.eval import figures
    from smsl_train.eval.logs import curves_over_seeds

    metrics: dict[str, dict[str, dict[str, float]]] = {}  # metric -> preset -> aggregate
    per_run: dict[str, list[dict[str, float]]] = {}
    for name, reps in reports.items():
        per_run[name] = [summary_metrics(r) for r in reps]
        keys = sorted(set().union(*per_run[name]))
        for key in keys:
            vals = [m[key] for m in per_run[name] if key in m]
            if vals:
                metrics.setdefault(key, {})[name] = aggregate(vals)
    fig_dir = out / "figures"
    figs = {}
    series, spread = curves_over_seeds({n: [r["training_logs"] for r in reps] for n, reps in reports.items()},
                                       CURVE_TAGS)
    if series:
        figs["curves"] = figures.curves(series, fig_dir / "ablation_curves.png",
                                        f"training curves, mean +- std over seeds {list(cfg.seeds)} (Figure 8a)",
                                        spread=spread)
    surv_keys = sorted(k for k in metrics if k.startswith("survival/") and k.endswith("/mean"))
    if surv_keys:
        figs["survival"] = _survival_bars(metrics, surv_keys, list(reports), fig_dir / "ablation_survival.png")
    data = {
        "config": dataclasses.asdict(cfg),
        "runs": {k: [str(p) for p in v] for k, v in runs.items()},
        "metrics": metrics,
        "per_run": per_run,
        "figures": {k: f"figures/{p.name}" for k, p in figs.items()},
        "failed": dict(failed or {}),
    }
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "ablation.json"
    write_text_atomic(json_path, json.dumps(data, indent=1))
    md_path = out / "ablation.md"
    write_text_atomic(md_path, _markdown(cfg, metrics, list(reports), runs, figs, out, failed or {}))
    return AblationPaths(out, md_path, json_path, figs, runs, dict(failed or {}))


def _survival_bars(metrics, keys, presets, path: Path) -> Path:
    import numpy as np

    from smsl_train.eval.figures import _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.5 + 1.6 * len(keys), 3.0))
    width = 0.8 / max(1, len(presets))
    x = np.arange(len(keys))
    for i, name in enumerate(presets):
        mean = [metrics[k].get(name, {}).get("mean", np.nan) for k in keys]
        std = [metrics[k].get(name, {}).get("std", 0.0) for k in keys]
        ax.bar(x + (i - (len(presets) - 1) / 2) * width, mean, width, yerr=std, capsize=3, label=name)
    ax.set_xticks(x, [k.split("/")[1] for k in keys])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mean survival over pairs")
    ax.legend(fontsize=8)
    ax.set_title("survival per preset (mean +- std over seeds)", fontsize=10)
    return _save(fig, path)


def _markdown(cfg: AblationConfig, metrics, presets, runs, figs, out: Path, failed: dict[str, str]) -> str:
    md = ["# SMSL ablation", "",
          f"Presets {', '.join(presets)}; seeds {list(cfg.seeds)}; {cfg.iterations} iterations of "
          f"{cfg.num_envs} environments each (`{cfg.size}` size); each run evaluated with {cfg.eval.agents} agents per "
          f"skill pair and {cfg.eval.dtw_agents} per command (`smsl-train eval`). Cells: mean +- std (sample) over "
          "seeds [min, max]; n < seeds where a metric had no value in some run (e.g. DTW when no agent lived "
          "through the window).", ""]
    header = ["metric"] + presets
    rows = []
    for key in sorted(metrics):
        row = [f"`{key}`"]
        for name in presets:
            a = metrics[key].get(name)
            row.append("n/a" if a is None else
                       f"{a['mean']:.3g} +- {a['std']:.2g} [{a['min']:.3g}, {a['max']:.3g}]"
                       + ("" if a["n"] == len(cfg.seeds) else f" (n={a['n']})"))
        rows.append(row)
    md += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    md += [""]
    for key, title in (("curves", "Training curves"), ("survival", "Survival")):
        if key in figs:
            md += [f"## {title}", "", f"![{key}](figures/{figs[key].name})", ""]
    md += ["## Runs", ""]
    for name, dirs in runs.items():
        md += [f"- {name}: " + ", ".join(f"[{d.name}]({os.path.relpath(d / 'eval' / 'report.md', out)})"
                                        for d in dirs)]
    md += [""]
    if failed:
        md += ["## Failed jobs", "", "Left out of the comparison above:", ""]
        md += [f"- {name}: {reason}" for name, reason in failed.items()]
        md += [""]
    return "\n".join(md)
