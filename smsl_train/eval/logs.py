"""Training curves read back from a run folder's TensorBoard event files (what the trainer logs,
docs/trainer.md: ACSM weights and probabilities per skill, rewards, episode length, AMP)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# Curves the report draws (Figures 7 and 8a); every other scalar is read too and goes to the JSON.
ACSM_PREFIXES = ("ACSM/weight_", "ACSM/probability_", "ACSM/score_", "ACSM/mean_goal_")
REWARD_TAGS = ("Train/mean_reward", "Train/mean_episode_length", "/reward/style", "/reward/goal", "/reward/total",
               "AMP/d_expert", "AMP/d_policy")


def read_scalars(run_dir: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """tag -> (iterations (n,) int, values (n,) float) over all event files of the folder (not
    its subfolders), a later file's value winning at the same iteration (a resumed run)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(Path(run_dir).glob("events.out.tfevents.*"), key=lambda p: p.stat().st_mtime)
    merged: dict[str, dict[int, float]] = {}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        try:
            acc.Reload()
        except Exception as exc:  # a truncated event file (killed run): keep what the others hold
            print(f"smsl-train: note: {f}: unreadable TensorBoard events ({type(exc).__name__}); skipped")
            continue
        for tag in acc.Tags().get("scalars", []):
            series = merged.setdefault(tag, {})
            for ev in acc.Scalars(tag):
                series[int(ev.step)] = float(ev.value)
    out = {}
    for tag, series in merged.items():
        steps = np.array(sorted(series), dtype=np.int64)
        out[tag] = (steps, np.array([series[s] for s in steps], dtype=np.float64))
    return out


def acsm_curves(scalars: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, dict[str, tuple]]:
    """prefix name ('weight', 'probability', 'score', 'mean_goal') -> skill -> (iterations, values)."""
    out: dict[str, dict[str, tuple]] = {}
    for tag, series in scalars.items():
        for prefix in ACSM_PREFIXES:
            if tag.startswith(prefix):
                out.setdefault(prefix.split("/")[1].rstrip("_"), {})[tag[len(prefix):]] = series
    return out


def curves_json(scalars: dict[str, tuple[np.ndarray, np.ndarray]], tags=None) -> dict[str, dict[str, list]]:
    """``scalars`` (:func:`read_scalars`) as JSON: tag -> {"iterations": [...], "values": [...]},
    non-finite values as None, for ``tags`` (those logged; default all, sorted)."""
    tags = sorted(scalars) if tags is None else [t for t in tags if t in scalars]
    return {t: {"iterations": scalars[t][0].tolist(),
                "values": [round(float(v), 5) if np.isfinite(v) else None for v in scalars[t][1]]} for t in tags}


def mean_over_seeds(logs: list[dict], tag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``logs``: one dict per seed, tag -> {"iterations", "values"} (a report's training logs).
    The iterations common to every seed's log of ``tag``, and the mean and std over seeds there;
    None when a seed lacks the tag."""
    series = [lg.get(tag) for lg in logs]
    if not series or any(s is None or not s["iterations"] for s in series):
        return None
    common = sorted(set.intersection(*(set(s["iterations"]) for s in series)))
    if not common:
        return None
    vals = np.array([[dict(zip(s["iterations"], s["values"], strict=True))[i] for i in common] for s in series],
                    dtype=np.float64)
    return np.asarray(common), np.nanmean(vals, 0), np.nanstd(vals, 0)


def curves_over_seeds(logs_by_name: dict[str, list[dict]], tags) -> tuple[dict, dict]:
    """For figures.curves: (series, spread), tag -> name -> (iterations, mean) and (iterations,
    std) over the name's seeds (:func:`mean_over_seeds`); tags no seed logs left out."""
    series: dict[str, dict] = {}
    spread: dict[str, dict] = {}
    for tag in tags:
        for name, logs in logs_by_name.items():
            c = mean_over_seeds(logs, tag)
            if c is not None:
                series.setdefault(tag, {})[name] = (c[0], c[1])
                spread.setdefault(tag, {})[name] = (c[0], c[2])
    return series, spread
