"""Keyframe files -> expert clips: the clip of one file (with its provenance and check figures in
the metadata), its clip file, and the batch ``make motions`` runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataset_tools.clips.clip import Clip, source_provenance
from dataset_tools.keyframes.checks import KeyframeCheckConfig
from dataset_tools.keyframes.source import FORMAT, ROUND_DECIMALS, load_keyframes
from dataset_tools.keyframes.synthesis import synthesize

CONVERTER = "smsl-dataset keyframes"


def keyframes_to_clip(path: str | Path, config: KeyframeCheckConfig | None = None) -> Clip:
    """The clip a keyframe file describes (checked; InputError naming the file when it fails)."""
    import robots
    from dataset_tools.clips.mcap_io import _version

    src = load_keyframes(path)
    robot = robots.load(src.robot)
    motion = synthesize(src, robot, config)
    t_ns = np.round(np.arange(src.num_frames) * (1e9 / src.fps)).astype(np.int64)
    parameters = {"fps": src.fps, "cycles": src.cycles, "period_s": src.period_s, "round_decimals": ROUND_DECIMALS}
    meta = {
        "name": src.name,
        "licence": src.licence,
        "converter": CONVERTER,
        "converter_version": _version(),
        "source": source_provenance(src.path, FORMAT, parameters),
        "quality": motion.quality,
        "gait": {
            "period_s": src.period_s,
            "stance": {leg: list(v) for leg, v in sorted(src.stance.items())},
            "base_height_m": [round(float(motion.base_height.min()), 6), round(float(motion.base_height.max()), 6)],
        },
    }
    return Clip(
        robot=src.robot,
        joint_names=robot.joint_names,
        fps=src.fps,
        t_ns=t_ns,
        q=motion.q,
        base_quat_xyzw=motion.base_quat_xyzw,
        skill=src.skill,
        meta=meta,
    )


def convert_keyframes(path: str | Path, out: str | Path, config: KeyframeCheckConfig | None = None,
                      link_tf: bool = True) -> Clip:
    """Keyframe file -> clip file (atomic write). The entry point for ``smsl-dataset keyframes`` and
    for a ``convert`` dispatcher on ``.toml`` keyframe files. ``link_tf``: per-link TF on /tf."""
    from dataset_tools.clips.mcap_io import save_clip

    clip = keyframes_to_clip(path, config)
    save_clip(clip, out, link_tf=link_tf)
    return clip


def build_clips(
    sources: list[str | Path],
    out_dir: str | Path,
    plot_dir: str | Path | None = None,
    progress: bool = True,
    link_tf: bool = True,
) -> list[Path]:
    """Convert every keyframe file to ``out_dir/<file stem>.mcap`` (and a plot
    ``plot_dir/<stem>.png`` when given); what ``make motions`` runs. Returns the clip paths."""
    from tqdm import tqdm

    out_dir = Path(out_dir)
    written = []
    for src in tqdm(sorted(Path(s) for s in sources), desc="keyframes", unit="clip", disable=not progress):
        out = out_dir / f"{src.stem}.mcap"
        clip = convert_keyframes(src, out, link_tf=link_tf)
        if plot_dir is not None:
            from dataset_tools.render.plot import plot_clip

            plot_clip(clip, Path(plot_dir) / f"{src.stem}.png", title=f"{clip.meta['name']} ({clip.skill}, {src.name})")
        written.append(out)
    return written
