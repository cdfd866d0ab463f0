"""The evaluation report: ``report.md`` (Markdown, PNG figures beside it in ``figures/``) and
``report.json`` (every number of the report). Written into a temporary folder beside the target
and renamed into place, so an interrupted run leaves no half-written report."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smsl_train.eval import figures
from smsl_train.eval.gait import pattern_name
from smsl_train.eval.logs import REWARD_TAGS, acsm_curves, curves_json
from smsl_train.eval.survival import describe_causes

FIGURES = ("survival", "velocity_tracking", "dtw_noise", "correspondence", "tsne", "acsm", "training_curves")


@dataclass
class ReportPaths:
    folder: Path
    markdown: Path
    json: Path
    figures: dict[str, Path]
    video: Path | None


def _num(v):
    if v is None:
        return None
    v = float(v)
    return None if not np.isfinite(v) else round(v, 5)


def _fmt(v, spec=".3f") -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def _finite(obj):
    """The JSON tree with NaN/Inf floats as null (report.json is strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def results_json(results, info: dict) -> dict:
    cfg = results.config
    own = results.own_clip_dtw()
    out = {
        "info": info,
        "eval_config": dataclasses.asdict(cfg),
        "seconds": {k: round(v, 2) for k, v in results.seconds.items()},
        "survival": [s.to_json() for s in results.survival],
        "commands": [dataclasses.asdict(c) for c in results.commands],
        "clips": [{"name": r.name, "skill": r.skill, "frames_at_policy_rate": len(r.q), "base_speed_mps": r.base_speed}
                  for r in results.references],
        "command_rollouts": [ro.to_json() for ro in results.rollouts],
        "correspondence": {ro.condition: c.to_json() for ro, c in zip(results.rollouts, results.correspondence,
                                                                      strict=True)},
        "dtw_own_clip": {ro.condition: {cmd.name: _num(own[i, k]) for k, cmd in enumerate(results.commands)}
                         for i, ro in enumerate(results.rollouts)},
        "training_logs": curves_json(results.scalars),
    }
    if results.sweeps:
        out["velocity_sweep"] = [sw.to_json() for sw in results.sweeps]
    if results.tsne is not None:
        t = results.tsne
        labels = sorted(set(t.points.label))
        out["tsne"] = {
            "points": len(t.points.x),
            "kl_divergence": _num(t.kl_divergence),
            "count_per_label": {lab: int(sum(1 for v in t.points.label if v == lab)) for lab in labels},
            "embedding": [[round(float(a), 3), round(float(b), 3)] for a, b in t.embedding],
            "label": list(t.points.label),
            "agent": t.points.agent.tolist(),
            "step": t.points.step.tolist(),
        }
    return _finite(out)


def write_report(results, out_dir: str | Path, info: dict) -> ReportPaths:
    """Write report.md, report.json and figures/ into out_dir (replacing an earlier report)."""
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        video = info.get("video")
        if video and (out / video).is_file():  # the video was rendered into the target folder first
            shutil.move(str(out / video), tmp / video)
        figs = _write_figures(results, tmp / "figures")
        data = results_json(results, info)
        data["figures"] = {k: f"figures/{p.name}" for k, p in figs.items()}
        (tmp / "report.json").write_text(json.dumps(data, indent=1, allow_nan=False))
        (tmp / "report.md").write_text(_markdown(results, info, figs))
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    figs = {k: out / "figures" / p.name for k, p in figs.items()}
    return ReportPaths(out, out / "report.md", out / "report.json", figs,
                       (out / info["video"]) if info.get("video") else None)


def _write_figures(results, folder: Path) -> dict[str, Path]:
    figs = {}
    if results.survival:
        figs["survival"] = figures.survival_heatmaps(results.survival, folder / "survival.png")
        figs["velocity_tracking"] = figures.velocity_tracking(results.survival, folder / "velocity_tracking.png")
    names = [c.name.split(" (")[0] + f"\n({results.references[c.clip].name})" for c in results.commands]
    figs["dtw_noise"] = figures.dtw_bars([ro.condition for ro in results.rollouts], names, results.own_clip_dtw(),
                                         folder / "dtw_noise.png")
    clean = results.correspondence[0]
    figs["correspondence"] = figures.correspondence_heatmap(
        clean, folder / "correspondence.png",
        f"command -> clip DTW ({results.rollouts[0].condition}); red: closest clip")
    if results.tsne is not None:
        t = results.tsne
        figs["tsne"] = figures.tsne_plot(t.embedding, t.points.label, t.points.agent, t.points.step,
                                         folder / "tsne.png")
    acsm = acsm_curves(results.scalars)
    panels = {f"ACSM {kind}": acsm[kind] for kind in ("weight", "probability", "score", "mean_goal") if kind in acsm}
    if panels:
        figs["acsm"] = figures.curves(panels, folder / "acsm.png", "ACSM per skill over training (Figure 7)")
    rewards = {tag: {tag.split("/")[-1]: results.scalars[tag]} for tag in REWARD_TAGS if tag in results.scalars}
    if rewards:
        figs["training_curves"] = figures.curves(rewards, folder / "training_curves.png", "training curves")
    return figs


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _markdown(results, info: dict, figs: dict[str, Path]) -> str:
    """report.md: the header, then one section per part of the evaluation (each a list of lines)."""
    md = _header_section(results, info)
    md += _survival_section(results, figs)
    md += _velocity_section(results, figs)
    md += _gait_section(results)
    md += _dtw_section(results, figs)
    md += _correspondence_section(results, figs)
    md += _tsne_section(results)
    md += _training_section(results, figs)
    md += _time_section(results)
    return "\n".join(md)


def _header_section(results, info: dict) -> list[str]:
    """Title, checkpoint, clips, when it was written and how long the evaluation took; the video link."""
    md = ["# SMSL evaluation report", ""]
    md += [f"- checkpoint: `{info.get('checkpoint')}` (preset `{info.get('preset')}`, iteration {info.get('iteration')})",
           f"- clips: {', '.join('`' + Path(c).name + '`' for c in info.get('clips', []))}",
           f"- written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; evaluation took "
           f"{results.seconds.get('total', sum(results.seconds.values())):.0f} s; every number is in `report.json`",
           ""]
    if info.get("video"):
        md += [f"Video of the policy under the schedule `{info.get('video_schedule')}`: [{info['video']}]({info['video']})",
               ""]
    return md


def _survival_section(results, figs: dict[str, Path]) -> list[str]:
    """One table per terrain over the ordered skill pairs: survival, deaths per half, time to
    death, what ended the episodes, censored agents and each half's upright share."""
    cfg = results.config
    md = ["## Survival over ordered skill pairs (section 5.1, Figure 5)", "",
          f"{cfg.agents} agents per pair from the same start ({cfg.start}: "
          + ("frame 0 of the first clip of the first skill" if cfg.start == "expert" else "default pose, at rest")
          + f"), the skill command switches at step {cfg.switch_step} of {cfg.steps}; c_v uniform in the training "
          "range per agent and half. An agent dies when its episode terminates (fall); time-outs at the rough "
          "patch's edge are counted apart (censored) and not as deaths. Upright: the share of each half's living "
          "steps, outside the settle window, that pass the upright rule of the gait table below (a biped half "
          "that lives on four feet survives but reads 0 here).", ""]
    for s in results.survival:
        rows = []
        for a, first in enumerate(s.skills):
            for b, second in enumerate(s.skills):
                life = s.median_life_s[a, b]
                why = describe_causes(s.death_causes[a, b])
                up = " / ".join("-" if np.isnan(v) else f"{v:.2f}" for v in s.upright_share[a, b])
                rows.append([first, second, f"{s.rate[a, b]:.3f}", str(s.died_first_half[a, b]),
                             str(s.died_second_half[a, b]), "-" if np.isnan(life) else f"{life:.2f}",
                             why or "-", str(s.censored[a, b]), up])
        md += [f"**{s.terrain}** (mean survival {s.rate.mean():.3f})", "",
               _table(["first", "then", "survival", "died before switch", "died after switch",
                       "median time to death (s)", "ended by", "censored", "upright 1st / 2nd half"], rows), ""]
    if "survival" in figs:
        md += ["![survival](figures/survival.png)", ""]
    return md


def _velocity_section(results, figs: dict[str, Path]) -> list[str]:
    """Velocity tracking error per skill over the survival runs, and per command on the clean
    command rollouts."""
    cfg = results.config
    md = ["## Velocity tracking", "",
          f"Mean |v - target| over living agents' steps, leaving out {cfg.settle_steps} steps after the start and "
          "after the switch (target c_v for the quadruped, -|c_v| for the biped, eq. 16).", ""]
    rows = [[s.terrain, name, _fmt(s.velocity_abs_error[name]), _fmt(fit[name][0], ".2f"),
             _fmt(fit[name][1], "+.3f"), str(s.velocity_samples[name])]
            for s in results.survival for fit in [s.velocity_fit()] for name in s.skills]
    if rows:
        md += ["From the survival runs (c_v uniform in the range). Gain and offset: the least-squares line "
               "through each agent's mean velocity per half against its target (gain 1, offset 0: tracking; "
               "a gain of 0.6 reaches 60 % of every command):", "",
               _table(["terrain", "skill", "mean abs error (m/s)", "gain", "offset (m/s)", "agent-steps"], rows), ""]
    clean = results.rollouts[0]
    rows = [[c.name, f"{t:+.2f}", _fmt(m, "+.3f"), _fmt(e), f"{s}/{clean.agents}"]
            for c, t, m, e, s in zip(clean.commands, clean.velocity_target, clean.velocity_mean,
                                     clean.velocity_abs_error, clean.survived, strict=True)]
    md += [f"Per command ({cfg.dtw_terrain} terrain, {clean.condition}, {cfg.dtw_steps} steps):", "",
           _table(["command", "target (m/s)", "mean v (m/s)", "mean abs error (m/s)", "survived"], rows), ""]
    for sw in results.sweeps:
        ro = sw.rollouts
        gain, offset = sw.line()
        md += [f"Velocity sweep, {sw.skill} ({cfg.dtw_terrain} terrain, clean, {ro.agents} agents per command, "
               f"{cfg.dtw_steps} steps): gain {_fmt(gain, '.3f')}, offset {_fmt(offset, '+.3f')} m/s.", "",
               _table(["c_v (m/s)", *[f"{c.velocity:+.2f}" for c in ro.commands]],
                      [["target", *[f"{t + 0.0:+.2f}" for t in ro.velocity_target]],  # + 0.0: no "-0.00"
                       ["mean v", *[_fmt(m, "+.3f") for m in ro.velocity_mean]],
                       ["survived", *[str(s) for s in ro.survived]]]), ""]
    if "velocity_tracking" in figs:
        md += ["![velocity tracking](figures/velocity_tracking.png)", ""]
    return md


def _gait_section(results) -> list[str]:
    """Gait statistics per terrain and commanded skill (upright share, duty, touchdowns, patterns)."""
    cfg = results.config
    md = ["## Gait", "",
          "Over the survival runs' steps of the velocity table above: upright = nose-up pitch at least "
          f"{cfg.upright_min_pitch:g} rad and both front feet at least {cfg.upright_min_front_feet:g} m up; duty = "
          "share of steps a foot touches the ground; touchdowns per second per foot; the share of steps in each of "
          "the skill's gait patterns (the feet in contact) and the changes between those patterns per second "
          "(what the gait reward, eq. 9, pays for). A biped that walks alternates HL and HR support.", ""]
    rows = [[s.terrain, g.skill, _fmt(g.upright_fraction, ".2f"), " / ".join(_fmt(v, ".2f") for v in g.duty_factor),
             " / ".join(_fmt(v, ".2f") for v in g.touchdowns_per_s),
             ", ".join(f"{pattern_name(p)} {_fmt(f, '.2f')}" for p, f in zip(g.patterns, g.pattern_fraction,
                                                                              strict=True)),
             _fmt(g.phase_switches_per_s, ".2f")]
            for s in results.survival for g in s.gait.values()]
    md += [_table(["terrain", "skill", "upright", "duty FL / FR / HL / HR", "touchdowns/s FL / FR / HL / HR",
                   "gait patterns", "pattern changes/s"], rows), ""]
    return md


def _dtw_section(results, figs: dict[str, Path]) -> list[str]:
    """DTW of each command's rollouts against its own clip, per noise condition (Tables 3-4)."""
    cfg = results.config
    clean = results.rollouts[0]
    own = results.own_clip_dtw()
    md = ["## DTW against the expert clips, clean and with observation noise (Tables 3-4)", "",
          f"{cfg.dtw_agents} agents per command from random frames of its skill's clips, the command held for "
          f"{cfg.dtw_steps} steps on the {cfg.dtw_terrain} terrain; the last {clean.window} steps of every agent "
          f"that lived through them are compared with the clip's first {clean.window} frames (joint positions, rad; "
          "DTW = sqrt of the summed squared distances along the best warping path, dtaidistance). Noise is uniform "
          "and additive on the policy's observation only.", ""]
    header = ["condition"] + [f"{c.name}" for c in results.commands]
    rows = []
    for i, ro in enumerate(results.rollouts):
        rows.append([ro.condition] + [f"{_fmt(own[i, k], '.2f')} ({ro.survived[k]}/{ro.agents})"
                                      for k in range(len(results.commands))])
    md += [_table(header, rows), "", "(in brackets: agents that lived through the window)", ""]
    if "dtw_noise" in figs:
        md += ["![dtw](figures/dtw_noise.png)", ""]
    return md


def _correspondence_section(results, figs: dict[str, Path]) -> list[str]:
    """Per noise condition: mean DTW of every command against every clip, and whether the match is one-to-one."""
    md = ["## Command-to-skill correspondence (Figure 6)", "",
          "Mean DTW of each command's trajectories (rows) against every clip (columns); each command should be "
          "closest to its own clip, and each clip closest to one command.", ""]
    for ro, corr in zip(results.rollouts, results.correspondence, strict=True):
        rows = [[cmd] + [_fmt(v, ".2f") for v in corr.mean[c]] + [corr.clips[corr.best_clip[c]]
                                                                  if corr.best_clip[c] >= 0 else "n/a"]
                for c, cmd in enumerate(corr.commands)]
        ok = corr.correct
        matched = "" if ok is None else f"; commands matching their own clip: {sum(ok)}/{len(ok)}"
        md += [f"**{ro.condition}**: one-to-one {'yes' if corr.one_to_one else 'no'}{matched}", "",
               _table(["command"] + corr.clips + ["closest clip"], rows), ""]
    if "correspondence" in figs:
        md += ["![correspondence](figures/correspondence.png)", ""]
    return md


def _tsne_section(results) -> list[str]:
    """The t-SNE embedding's points and KL divergence (no section without an embedding)."""
    if results.tsne is None:
        return []
    cfg = results.config
    t = results.tsne
    counts = {lab: sum(1 for v in t.points.label if v == lab) for lab in sorted(set(t.points.label))}
    return ["## t-SNE of joint trajectories (Figure 8b)", "",
            f"{len(t.points.x)} points: {cfg.tsne_agents} recorded agents per skill pair of the flat survival run "
            f"(transitions: the first {cfg.transition_steps} steps after a switch to the other skill, drawn as "
            f"lines) and the expert clips' frames. KL divergence {t.kl_divergence:.3f}. Points per label: "
            + ", ".join(f"{k} {v}" for k, v in counts.items()), "",
            "![t-SNE](figures/tsne.png)", ""]


def _training_section(results, figs: dict[str, Path]) -> list[str]:
    """Last and largest value of the reward and ACSM training logs, and their figures."""
    md = ["## Training (Figures 7 and 8a)", ""]
    if not results.scalars:
        return md + ["No TensorBoard event files in the run folder: no training curves.", ""]
    last = []
    for tag in (*REWARD_TAGS, *sorted(t for t in results.scalars if t.startswith("ACSM/"))):
        if tag in results.scalars:
            x, y = results.scalars[tag]
            last.append([f"`{tag}`", str(int(x[-1])), _fmt(y[-1], ".4g"), _fmt(y.max(), ".4g")])
    md += [_table(["tag", "last iteration", "last value", "max"], last), ""]
    if "acsm" in figs:
        md += ["![ACSM](figures/acsm.png)", ""]
    else:
        md += ["No ACSM curves logged.", ""]
    if "training_curves" in figs:
        md += ["![training curves](figures/training_curves.png)", ""]
    return md


def _time_section(results) -> list[str]:
    """Seconds each part of the evaluation took."""
    return ["## Time", "", _table(["part", "seconds"], [[k, f"{v:.1f}"] for k, v in results.seconds.items()]), ""]
