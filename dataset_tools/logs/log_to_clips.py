"""Log -> clips: read (``sources``), map (``mapping``), process (``processing``), validate, write.

Every clip is written to a temporary file beside its target, validated there with
``dataset_tools.clips.validate.validate_file``, and only then renamed into place; a clip with error
findings is refused (and nothing of the run is written) unless ``force``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from dataset_tools.clips.clip import Clip, source_provenance
from dataset_tools.clips.output import write_validated_clips
from dataset_tools.files import InputError
from dataset_tools.logs.mapping import apply_mapping, identity_mapping, load_mapping
from dataset_tools.logs.processing import ClipPiece, ProcessingConfig, process
from dataset_tools.logs.sources import read_log

CONVERTER = "smsl-dataset convert"


@dataclass
class ConvertOptions:
    robot: str = "solo8"
    mapping: str | Path | None = None  # TOML mapping file; None: log names are the robot's joint names
    format: str | None = None  # source reader name (sources.SOURCE_READERS); None: recognise the input
    topic: str | None = None  # JointState topic of a bag
    orientation: str = "auto"  # bag orientation source: auto, none, or a topic
    fps_in: float | None = None  # sample rate of a log without a time column
    time_column: str | None = None  # CSV time column name, when not one of the usual names
    processing: ProcessingConfig = field(default_factory=ProcessingConfig)
    skill: str | None = None  # label of clips that no segment labels
    licence: str | None = None
    force: bool = False  # write clips with error findings
    link_tf: bool = True  # per-link transforms on /tf


@dataclass
class ConvertResult:
    written: list[Path]
    reports: list  # validate.Report per clip, in written order
    notes: list[str]
    log_samples: int


def output_paths(out: Path, log_path: Path, pieces: list[ClipPiece]) -> list[Path]:
    """OUT.mcap for a single clip; OUT_01[_skill].mcap ... for several; a folder OUT (no .mcap
    suffix) gets <log name>_01[_skill].mcap ..."""
    if out.suffix == ".mcap":
        if len(pieces) == 1:
            return [out]
        folder, stem = out.parent, out.stem
    else:
        folder, stem = out, log_path.stem if log_path.suffix else log_path.name
    return [folder / f"{stem}_{k + 1:02d}{'_' + p.skill if p.skill else ''}.mcap" for k, p in enumerate(pieces)]


def _source(path: Path, fmt: str, params: dict, time_range_s, details: dict) -> dict:
    if path.is_file():
        src = source_provenance(path, fmt, params, time_range_s)
    else:  # a bag folder: one digest over its storage files (and metadata.yaml) in name order
        digest = hashlib.sha256()
        files = sorted(
            p for p in path.iterdir() if p.is_file() and (p.suffix in (".mcap", ".db3") or p.name == "metadata.yaml")
        )
        for p in files:
            digest.update(p.name.encode() + b"\0")
            digest.update(p.read_bytes())
        src = {
            "format": fmt,
            "file": path.name,
            "sha256": digest.hexdigest(),
            "parameters": dict(params),
            "time_range_s": list(time_range_s),
            "sha256_of": "file names and bytes of " + ", ".join(p.name for p in files),
        }
    src["reader"] = details
    return src


def convert_log(path: str | Path, out: str | Path, options: ConvertOptions | None = None) -> ConvertResult:
    import robots
    from dataset_tools.clips.mcap_io import _version

    opts = options or ConvertOptions()
    path, out = Path(path), Path(out)
    spec = robots.load(opts.robot)
    log = read_log(
        path, opts.format, topic=opts.topic, orientation=opts.orientation, fps=opts.fps_in, time_column=opts.time_column
    )
    if opts.mapping is not None:
        mapping = load_mapping(opts.mapping, spec.joint_names)
        if mapping.robot and mapping.robot != spec.name:
            raise InputError(f"mapping is for robot '{mapping.robot}', converting for '{spec.name}'", opts.mapping)
    else:
        mapping = identity_mapping(spec.joint_names, log.units or "rad")
    mapped = apply_mapping(log, mapping)
    pieces, notes = process(mapped, opts.processing)
    notes = list(log.notes) + notes
    cfg = opts.processing
    params = {
        "robot": spec.name,
        "topic": opts.topic,
        "orientation": opts.orientation,
        "fps_in": opts.fps_in,
        "fps": cfg.fps,
        "max_gap_s": cfg.max_gap_s,
        "stale_s": cfg.stale_s,
        "unwrap": cfg.unwrap,
        "lowpass_hz": cfg.lowpass_hz,
        "lowpass_order": cfg.lowpass_order,
        "trim_still": cfg.trim_still,
        "still_tol_rad": cfg.still_tol_rad,
        "min_clip_s": cfg.min_clip_s,
        "segments": [[s.start_s, s.end_s, s.skill] for s in cfg.segments],
        "mapping": mapping.describe() if opts.mapping is not None else f"identity ({mapping.joints[0].units})",
    }
    targets = output_paths(out, path, pieces)
    clips = []
    for piece in pieces:
        meta = {
            "converter": CONVERTER,
            "converter_version": _version(),
            "source": _source(path, log.format, params, piece.time_range_s, mapped.details)
            | {"processing": piece.steps},
            "quality": {
                "source_samples": log.num_samples,
                "frames": int(piece.t_ns.size),
                "base_orientation": log.base_source or "assumed level (identity): no orientation source",
            },
        }
        if opts.licence:
            meta["licence"] = opts.licence
        clip = Clip(
            spec.name,
            spec.joint_names,
            cfg.fps,
            piece.t_ns,
            piece.q,
            piece.base_quat_xyzw,
            skill=piece.skill or opts.skill,
            meta=meta,
        )
        clips.append(clip)
    reports = write_validated_clips(clips, targets, path, force=opts.force, link_tf=opts.link_tf)
    return ConvertResult(targets, reports, notes, log.num_samples)
