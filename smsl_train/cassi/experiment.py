"""``smsl-train experiment sta``: the SMSL paper's first experiment (section 5.1). Train cassi,
cassi-pos and cassi-sta over seeds on the six gaits, evaluate each (``evaluate.py``) and write one
report: survival heatmaps over all ordered skill pairs (Figure 5), the command-skill
correspondence matrices (Figure 6), DTW to the expert under observation noise (Tables 3-4), mean
and spread over seeds, and whether the paper's two claims hold in this run.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.files import write_text_atomic
from smsl_train.cassi.config import CASSI_PRESETS, CassiEvalConfig, StaExperimentConfig
from smsl_train.cassi.evaluate import evaluate_cassi

# Training curves the report draws: episode length (survival while training), the imitation,
# skill and velocity-tracking rewards (unweighted), the ensemble's accuracy on the policy's windows.
CURVE_TAGS = ("Train/mean_episode_length", "/reward/style", "/reward/skill", "/reward/goal",
              "Cassi/classifier_accuracy", "/reward/disdain")


@dataclass
class StaExperimentPaths:
    markdown: Path
    json: Path
    figures: list[Path]


def _train_config(name: str, seed: int, cfg: StaExperimentConfig):
    from smsl_train.trainer.config import preset

    train_cfg = preset(name, cfg.size, seed=seed)
    if cfg.num_envs is not None:
        train_cfg = dataclasses.replace(train_cfg, env=dataclasses.replace(train_cfg.env, num_envs=cfg.num_envs))
    if cfg.time_limit_min is not None:
        train_cfg = dataclasses.replace(train_cfg, time_limit_min=cfg.time_limit_min)
    return dataclasses.replace(train_cfg, save_interval=max(cfg.iterations, 1))


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _as_json(cfg) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _cached_evaluation(run_dir: Path, checkpoint_sha256: str, eval_cfg: CassiEvalConfig) -> dict | None:
    """The run's cassi_eval.json when it was made from this very checkpoint (by content) with
    these settings; None otherwise (missing, unreadable, another checkpoint or settings)."""
    try:
        data = json.loads((run_dir / "cassi_eval.json").read_text())
    except (OSError, ValueError):
        return None
    same = data.get("evaluation") == _as_json(eval_cfg) and data.get("checkpoint_sha256") == checkpoint_sha256
    return data if same else None


def evaluate_run(run_dir: str | Path, eval_cfg: CassiEvalConfig, checkpoint: str | Path | None = None,
                 reuse: bool = False) -> dict:
    """Evaluate a Cassi run folder's checkpoint (its newest by default) on the run's clips; writes
    ``<run>/cassi_eval.json`` and returns its contents (with "preset", "seed", "checkpoint").
    ``reuse``: return the run's cassi_eval.json instead where it was made from the same
    checkpoint with the same settings."""
    from dataset_tools.files import InputError
    from smsl_train.cassi.env import CassiEnv
    from smsl_train.cassi.setup import clip_labels
    from smsl_train.trainer.runner import load_actor, load_motions, read_run_config, resolve_checkpoint

    run_dir = Path(run_dir)
    train_cfg, paths = read_run_config(run_dir)
    if not train_cfg.cassi.enabled:
        raise InputError(f"not a Cassi baseline run (preset {train_cfg.name}); evaluate it with `smsl-train eval`",
                         run_dir)
    missing = [p for p in paths if not Path(p).is_file()]
    if missing or not paths:
        raise InputError("the run's expert clips are missing", missing[0] if missing else run_dir)
    checkpoint = resolve_checkpoint(run_dir, checkpoint)
    eval_cfg = dataclasses.replace(eval_cfg, seed=train_cfg.seed)
    digest = _sha256(checkpoint)
    if reuse:
        cached = _cached_evaluation(run_dir, digest, eval_cfg)
        if cached is not None:
            return cached
    motions = load_motions(paths, unlabelled=True)
    env = CassiEnv(dataclasses.replace(train_cfg.env, num_envs=2), train_cfg.cassi, expert=motions)
    actor = load_actor(checkpoint, train_cfg, env)
    res = evaluate_cassi(actor, train_cfg, motions, clip_labels(paths), eval_cfg)
    from smsl_train.eval.logs import curves_json, read_scalars
    from smsl_train.trainer.checkpoint_file import read_checkpoint

    data = {"preset": train_cfg.name, "seed": train_cfg.seed, "checkpoint": str(checkpoint),
            # a checkpoint's "iter" is the index of its last iteration: 1,200 iterations save model_1199
            "iterations": int(read_checkpoint(checkpoint).get("iter", -2)) + 1, "num_envs": train_cfg.env.num_envs,
            "checkpoint_sha256": digest, "evaluation": _as_json(eval_cfg),
            **res.to_json(),
            "training_logs": curves_json(read_scalars(run_dir), CURVE_TAGS)}
    write_text_atomic(run_dir / "cassi_eval.json", json.dumps(data, indent=1))
    return data


def run_sta_experiment(cfg: StaExperimentConfig, motion_paths: Sequence[str | Path], out_dir: str | Path,
                       progress: bool = False) -> StaExperimentPaths:
    """Train every preset x seed into ``out_dir/runs/<preset>-seed<seed>``, evaluate each, report."""
    from smsl_train.trainer.runner import build_runner, load_motions, train

    out = Path(out_dir)
    motions = load_motions(motion_paths, unlabelled=True)
    run_dirs = []
    for name in cfg.presets:
        for seed in cfg.seeds:
            train_cfg = _train_config(name, seed, cfg)
            run_dir = out / "runs" / f"{name}-seed{seed}"
            runner = build_runner(train_cfg, motions, log_dir=run_dir, motion_paths=motion_paths)
            limit = None if train_cfg.time_limit_min is None else 60.0 * train_cfg.time_limit_min
            train(runner, cfg.iterations, progress=progress, time_limit_s=limit)
            run_dirs.append(run_dir)
    return report_runs(cfg, run_dirs, out)


def report_runs(cfg: StaExperimentConfig, run_dirs: Sequence[str | Path], out_dir: str | Path,
                reuse: bool = False) -> StaExperimentPaths:
    """Evaluate trained Cassi runs (newest checkpoint each) and write the report over them,
    grouped by preset (the seeds of a preset give the spread). ``reuse``: see evaluate_run."""
    results: dict[str, list[dict]] = {}
    runs: dict[str, list[str]] = {}
    for run_dir in run_dirs:
        data = evaluate_run(run_dir, cfg.eval, reuse=reuse)
        results.setdefault(data["preset"], []).append(data)
        runs.setdefault(data["preset"], []).append(str(run_dir))
    order = [p for p in CASSI_PRESETS if p in results]
    cfg = dataclasses.replace(cfg, presets=tuple(order),
                              seeds=tuple(sorted({d["seed"] for r in results.values() for d in r})))
    return write_sta_report(cfg, {p: results[p] for p in order}, runs, Path(out_dir))


def _mean_std(mats: list) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[[np.nan if v is None else v for v in row] for row in m] for m in mats], dtype=float)
    return _nan_mean_std(a)


def _nan_mean_std(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over seeds (axis 0), NaN where no seed has a value (no warning for those)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=0), np.nanstd(a, axis=0)


def _heatmaps(matrices: dict[str, np.ndarray], rows, cols, path: Path, title: str, cmap: str, fmt: str,
              vmin=None, vmax=None) -> Path:
    from smsl_train.eval.figures import _heatmap, _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(1, len(matrices), figsize=(1.5 + 4.2 * len(matrices), 4.0), squeeze=False)
    for ax, (name, m) in zip(axes[0], matrices.items(), strict=True):
        _heatmap(ax, m, rows, cols, cmap, fmt, vmin, vmax)
        ax.set_title(name)
    fig.suptitle(title)
    return _save(fig, path)


def _iterations(results: dict[str, list[dict]]) -> str:
    """The evaluated checkpoints' iterations: one figure when the runs agree, else per preset."""
    its = {n: sorted({r.get("iterations", -1) for r in res}) for n, res in results.items()}
    envs = sorted({r.get("num_envs", -1) for res in results.values() for r in res})
    where = f"{', '.join(f'{e:,}' for e in envs)} environments"
    if len({tuple(v) for v in its.values()}) == 1 and len(next(iter(its.values()))) == 1:
        return f"{next(iter(its.values()))[0]} iterations each, {where}"
    return "iterations " + "; ".join(f"{n} {', '.join(map(str, v))}" for n, v in its.items()) + f", {where}"


def _training_curves(results: dict[str, list[dict]], path: Path) -> Path | None:
    """One panel per logged tag, one line per preset (mean over its seeds, std shaded)."""
    from smsl_train.eval.figures import curves
    from smsl_train.eval.logs import curves_over_seeds

    series, spread = curves_over_seeds({n: [r.get("training_logs", {}) for r in res] for n, res in results.items()},
                                       CURVE_TAGS)
    if not series:
        return None
    return curves(series, path, "training curves (mean ± std over seeds)", spread=spread)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _pm(mean: float, std: float) -> str:
    return "n/a" if not np.isfinite(mean) else f"{mean:.2f} ± {std:.2f}"


def write_sta_report(cfg: StaExperimentConfig, results: dict[str, list[dict]], runs: dict[str, list[str]],
                     out: Path) -> StaExperimentPaths:
    """report.md, report.json and the figures of the experiment from each run's evaluation."""
    out.mkdir(parents=True, exist_ok=True)
    first = next(iter(results.values()))[0]
    commands, clips = first["commands"], first["clips"]
    figures: list[Path] = []
    summary: dict = {"presets": {}, "config": dataclasses.asdict(cfg), "runs": runs,
                     "iterations": {n: [r.get("iterations") for r in res] for n, res in results.items()}}
    md = ["# Experiment sta: Cassi, Cassi (pos), Cassi (STA) (SMSL paper section 5.1)", "",
          f"Presets {', '.join(cfg.presets)}; seeds {list(cfg.seeds)}; {_iterations(results)}; "
          f"survival: {cfg.eval.agents} agents per ordered pair of z, "
          f"{cfg.eval.steps} steps, z switches at step {cfg.eval.switch_step}; DTW: {cfg.eval.dtw_agents} agents "
          f"per z, {cfg.eval.dtw_steps} steps. Values: mean ± std over seeds.", ""]
    for terrain in cfg.eval.terrains:
        mats = {}
        for name, res in results.items():
            mean, std = _mean_std([r["survival"][terrain] for r in res])
            mats[name] = mean
            summary["presets"].setdefault(name, {})[f"survival_{terrain}"] = {
                "mean": mean.tolist(), "std": std.tolist(), "overall": float(np.nanmean(mean))}
        path = _heatmaps(mats, commands, commands, out / "figures" / f"survival_{terrain}.png",
                         f"Survival, {terrain} (row: first z, column: z after the switch)", "Blues", ".2f", 0, 1)
        figures.append(path)
        md += [f"## Survival on {terrain} (Figure 5)", "", f"![survival {terrain}](figures/{path.name})", "",
               _table(["preset", "mean survival over all pairs"],
                      [[n, f"{summary['presets'][n][f'survival_{terrain}']['overall']:.3f}"] for n in mats]), ""]
    mats = {}
    for name, res in results.items():
        mean, std = _mean_std([r["correspondence"]["mean_dtw"] for r in res])
        mats[name] = mean
        one = [bool(r["correspondence"]["one_to_one"]) for r in res]
        summary["presets"][name]["correspondence"] = {"mean_dtw": mean.tolist(), "std_dtw": std.tolist(),
                                                      "one_to_one_per_seed": one}
    path = _heatmaps(mats, commands, clips, out / "figures" / "correspondence.png",
                     "Command-skill DTW (row: z, column: clip; lighter = closer)", "Blues", ".1f")
    figures.append(path)
    md += ["## Command-skill correspondence (Figure 6)", "", f"![correspondence](figures/{path.name})", "",
           _table(["preset", "one-to-one (per seed)", "nearest clip per z (seed 0)"],
                  [[n, ", ".join(str(v) for v in summary["presets"][n]["correspondence"]["one_to_one_per_seed"]),
                    ", ".join(f"{c}: {b}" for c, b in zip(commands, results[n][0]["correspondence"]["best_clip"],
                                                          strict=True))]
                   for n in results]), ""]
    md += ["## DTW to the expert under observation noise (Tables 3-4)", "",
           "Per clip, the z nearest to it without noise, run under each noise condition (rad).", ""]
    for name, res in results.items():
        rows = []
        summary["presets"][name]["noise_dtw"] = {}
        for cond in cfg.eval.noise:
            vals = np.array([[np.nan if v is None else v for v in r["noise_dtw"][cond.name]] for r in res], dtype=float)
            mean, std = _nan_mean_std(vals)
            summary["presets"][name]["noise_dtw"][cond.name] = {"mean": mean.tolist(), "std": std.tolist()}
            rows.append([cond.name, *(_pm(m, s) for m, s in zip(mean, std, strict=True))])
        md += [f"### {name}", "", _table(["noise", *clips], rows), ""]
    path = _training_curves(results, out / "figures" / "training_curves.png")
    if path is not None:
        figures.append(path)
        md += ["## Training curves", "", f"![training curves](figures/{path.name})", ""]
    md += ["## The paper's claims here", ""]
    rough = cfg.eval.terrains[0]
    p = summary["presets"]
    if "cassi-pos" in p and "cassi-sta" in p:
        a, b = p["cassi-pos"][f"survival_{rough}"]["overall"], p["cassi-sta"][f"survival_{rough}"]["overall"]
        md.append(f"- STA raises cassi-pos survival on {rough}: {'yes' if b > a else 'no'} ({a:.3f} -> {b:.3f}).")
        o_pos = p["cassi-pos"]["correspondence"]["one_to_one_per_seed"]
        o_sta = p["cassi-sta"]["correspondence"]["one_to_one_per_seed"]
        md.append(f"- One-to-one command-skill correspondence: cassi-pos {sum(o_pos)}/{len(o_pos)} seeds, "
                  f"cassi-sta {sum(o_sta)}/{len(o_sta)} seeds.")
    else:
        md.append("- Needs both cassi-pos and cassi-sta.")
    md.append("")
    md_path = write_text_atomic(out / "report.md", "\n".join(md))
    json_path = write_text_atomic(out / "report.json", json.dumps(summary, indent=1))
    return StaExperimentPaths(md_path, json_path, figures)
