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
