"""The report's figures (matplotlib, Agg backend, PNG). Each function writes one file atomically
and returns its path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dataset_tools.files import write_atomic

DPI = 110
# Figure 8b's colours: trot blue, biped orange, transitions red (quadruped -> biped) and green.
LABEL_COLOURS = {
    "quadruped": "tab:blue",
    "biped": "tab:orange",
    "quadruped -> biped": "tab:red",
    "biped -> quadruped": "tab:green",
    "expert quadruped": "lightsteelblue",
    "expert biped": "navajowhite",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=DPI, bbox_inches="tight"), suffix=".png")
    finally:
        _plt().close(fig)


def _heatmap(ax, m: np.ndarray, rows: Sequence[str], cols: Sequence[str], cmap: str, fmt: str, vmin=None, vmax=None):
    im = ax.imshow(m, cmap=cmap, vmin=vmin, vmax=vmax)
    ax.set_xticks(range(len(cols)), cols, rotation=20, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    finite = m[np.isfinite(m)]
    mid = (finite.min() + finite.max()) / 2 if finite.size else 0
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            v = m[i, j]
            text = "n/a" if not np.isfinite(v) else format(v, fmt)
            dark = bool(np.isfinite(v) and v > mid)
            ax.text(j, i, text, ha="center", va="center", color="white" if dark else "black", fontsize=9)
    return im


def survival_heatmaps(results: Sequence, path: Path) -> Path:
    """One heatmap per terrain: survival rate of (first skill = row, second = column) (Figure 5)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(1.5 + 3.2 * len(results), 3.2), squeeze=False,
                             layout="constrained")
    for i, (ax, r) in enumerate(zip(axes[0], results, strict=True)):
        im = _heatmap(ax, r.rate, [f"{s} first" for s in r.skills], [f"then {s}" for s in r.skills], "Blues",
                      ".2f", 0.0, 1.0)
        if i:
            ax.set_yticklabels([])
        ax.set_title(f"survival, {r.terrain}\n({r.agents} agents per pair)", fontsize=10)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    return _save(fig, path)


def correspondence_heatmap(corr, path: Path, title: str) -> Path:
    """Mean DTW of each command (row) against each clip (column); the lightest is closest (Figure 6)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(corr.clips), 1.2 + 0.7 * len(corr.commands)))
    im = _heatmap(ax, corr.mean, corr.commands, corr.clips, "Blues", ".1f")
    for c, k in enumerate(corr.best_clip):
        if k >= 0:
            ax.add_patch(_plt().Rectangle((k - 0.5, c - 0.5), 1, 1, fill=False, edgecolor="tab:red", lw=2))
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, shrink=0.8, label="DTW (rad)")
    return _save(fig, path)


def dtw_bars(conditions: Sequence[str], commands: Sequence[str], values: np.ndarray, path: Path) -> Path:
    """values (conditions, commands): DTW against the command's own clip (Tables 3-4)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(5.0, 1.8 * len(commands)), 3.2))
    width = 0.8 / max(1, len(conditions))
    x = np.arange(len(commands))
    for i, cond in enumerate(conditions):
        v = np.where(np.isfinite(values[i]), values[i], 0.0)
        ax.bar(x + (i - (len(conditions) - 1) / 2) * width, v, width, label=cond)
        for j in np.nonzero(~np.isfinite(values[i]))[0]:
            ax.text(x[j] + (i - (len(conditions) - 1) / 2) * width, 0, "n/a", ha="center", va="bottom", fontsize=7,
                    rotation=90)
    ax.set_xticks(x, commands, rotation=10, fontsize=8)
    ax.set_ylabel("DTW to own clip (rad)")
    ax.legend(fontsize=8)
    ax.set_title("DTW of the policy's joint trajectories, clean and with observation noise", fontsize=10)
    return _save(fig, path)


def velocity_tracking(results: Sequence, path: Path) -> Path:
    """Per agent and half of the survival runs: mean forward velocity against its target."""
    from smsl_train.env import BIPED, SKILLS
    from smsl_train.eval.rollout import velocity_target

    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(4.0 * len(results), 3.6), squeeze=False,
                             layout="constrained")
    for ax, r in zip(axes[0], results, strict=True):
        target = velocity_target(r.half_skill, r.half_command, BIPED)
        for s, name in enumerate(SKILLS):
            m = (r.half_skill == s) & np.isfinite(r.half_velocity)
            ax.scatter(target[m], r.half_velocity[m], s=6, alpha=0.5, label=name,
                       color=LABEL_COLOURS.get(name))
        fit = r.velocity_fit()
        for name, (gain, offset, _) in fit.items():
            if np.isfinite(gain):
                x = target[r.half_skill == SKILLS.index(name)]
                x = np.array([x.min(), x.max()])
                ax.plot(x, gain * x + offset, lw=1.0, color="k", zorder=3)  # over the points it fits
        ax.plot([-0.5, 0.5], [-0.5, 0.5], "k--", lw=0.8)
        ax.set_xlabel("target forward velocity (m/s)")
        ax.set_ylabel("mean forward velocity (m/s)")
        err = ", ".join(f"{k} {v:.2f}" for k, v in r.velocity_abs_error.items() if np.isfinite(v))
        gains = ", ".join(f"{k} {g:.2f}" for k, (g, _, _) in fit.items() if np.isfinite(g))
        ax.set_title(f"{r.terrain}: mean |error| (m/s)\n{err}\ngain (lines) {gains}", fontsize=9)
        ax.legend(fontsize=8)
    return _save(fig, path)


def tsne_plot(y: np.ndarray, labels: Sequence[str], agent: np.ndarray, step: np.ndarray, path: Path) -> Path:
    """The t-SNE embedding coloured by label, transitions drawn as lines per agent (Figure 8b)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    labels = np.asarray(labels)
    order = sorted(set(labels), key=lambda s: (not s.startswith("expert"), " -> " in s, s))
    for lab in order:
        m = labels == lab
        ax.scatter(y[m, 0], y[m, 1], s=4 if lab.startswith("expert") else 6, color=LABEL_COLOURS.get(lab),
                   label=lab, alpha=0.8 if " -> " in lab else 0.5)
    for lab in [lab for lab in order if " -> " in lab]:
        m = labels == lab
        for a in np.unique(agent[m]):
            sel = np.nonzero(m & (agent == a))[0]
            sel = sel[np.argsort(step[sel])]
            ax.plot(y[sel, 0], y[sel, 1], color=LABEL_COLOURS.get(lab), lw=0.8, alpha=0.8)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(fontsize=7, markerscale=2, loc="best")
    ax.set_title("t-SNE of joint trajectories", fontsize=10)
    return _save(fig, path)


def curves(series: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], path: Path, title: str,
           spread: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] | None = None) -> Path:
    """One panel per entry of ``series`` (panel title -> line label -> (x, y)); ``spread`` (same
    keys) shades y +- spread."""
    plt = _plt()
    panels = [k for k, v in series.items() if v]
    if not panels:
        raise ValueError("no curves to draw")
    cols = min(3, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.9 * cols, 2.8 * rows), squeeze=False)
    for ax, name in zip(axes.flat, panels, strict=False):
        for label, (x, y) in series[name].items():
            line, = ax.plot(x, y, lw=1.2, label=label, color=LABEL_COLOURS.get(label))
            if spread and label in spread.get(name, {}):
                _, s = spread[name][label]
                ax.fill_between(x, y - s, y + s, color=line.get_color(), alpha=0.2)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("iteration", fontsize=8)
        ax.tick_params(labelsize=7)
        if len(series[name]) > 1:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
