"""Motion sources -> checked clips: read, retarget (``pipeline``) or fit (``monocular``), measure
(``metrics``), validate, write.

Inputs (``sources.SOURCE_READERS`` recognises them for ``smsl-dataset convert``): BVH, CSV of 3D
points, a ``KeypointSeq`` .npz (triangulated keypoints, metres z up), and 2D keypoints of a robot
(``Keypoints2D`` .npz, DeepLabCut CSV/H5, SLEAP HDF5, plain CSV) with one calibrated camera (the
monocular fit). A clip whose quality metrics break the thresholds, or that ``validate`` finds
errors in, is refused (nothing written) unless ``force``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from dataset_tools.clips.clip import Clip, source_provenance
from dataset_tools.clips.output import write_validated_clips
from dataset_tools.files import InputError, read_toml
from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.retarget.metrics import QualityThresholds, check_metrics, compute_metrics
from dataset_tools.retarget.pipeline import RetargetConfig

CONVERTER = "smsl-dataset convert"
MOTION_FORMATS = ("bvh", "points-csv", "keypoints3d", "keypoints2d")


@dataclass
class MotionOptions:
    robot: str = "solo8"
    mapping: str | Path | None = None  # skeleton map (3D sources); marker map (monocular, optional)
    format: str | None = None  # one of MOTION_FORMATS (None: recognised by the source table)
    fps_in: float | None = None  # source rate when the file has no times
    camera: str | None = None  # monocular: CALIBRATION.toml[:NAME]
    segments: tuple = ()  # logs.processing.Segment: source time ranges (s from the first sample)
    skill: str | None = None
    licence: str | None = None
    force: bool = False
    link_tf: bool = True  # per-link transforms on /tf
    config: RetargetConfig = field(default_factory=RetargetConfig)
    thresholds: QualityThresholds = field(default_factory=QualityThresholds)


@dataclass
class MotionResult:
    written: list[Path]
    clips: list[Clip]
    quality: list  # metrics.QualityReport per clip
    reports: list  # validate.Report per clip


def load_thresholds(path: str | Path) -> QualityThresholds:
    """QualityThresholds from a TOML file with any of its field names as keys."""
    path = Path(path)
    raw = read_toml(path, "thresholds")
    known = {f.name for f in fields(QualityThresholds)}
    bad = sorted(set(raw) - known)
    if bad:
        raise InputError(f"unknown threshold(s) {bad} (known: {', '.join(sorted(known))})", path)
    return QualityThresholds(**raw)


def read_3d(path: Path, fmt: str, smap, fps_in: float | None) -> KeypointSeq:
    from dataset_tools.retarget.motion_files import read_bvh, read_points_csv, to_metres_z_up

    if fmt == "bvh":
        return to_metres_z_up(read_bvh(path), smap.units, smap.up, path)
    if fmt == "points-csv":
        return to_metres_z_up(read_points_csv(path, fps_in), smap.units, smap.up, path)
    if fmt == "keypoints3d":
        seq = KeypointSeq.load(path)
        if smap.units not in (None, "m") or smap.up != "z":
            return to_metres_z_up(seq, smap.units or "m", smap.up, path)
        return seq
    raise InputError(f"not a 3D motion format '{fmt}'", path)


def _cut(seq, seg, path):
    """The part of a keypoint sequence inside a segment (s from its first sample)."""
    from dataset_tools.retarget.keypoints import Keypoints2D

    t = seq.t - seq.t[0]
    keep = (t >= seg.start_s - 1e-9) & (t <= seg.end_s + 1e-9)
    if keep.sum() < 2:
        raise InputError(f"segment {seg.start_s}:{seg.end_s} s holds fewer than 2 frames of the source "
                         f"({t[-1]:.3f} s long)", path)
    if isinstance(seq, Keypoints2D):
        return Keypoints2D(seq.names, seq.t[keep], seq.xy[keep], seq.confidence[keep], seq.camera, seq.provenance)
    return KeypointSeq(seq.names, seq.t[keep], seq.positions[keep], seq.confidence[keep], seq.provenance)


def convert_motion(path: str | Path, out: str | Path, options: MotionOptions | None = None, fmt: str | None = None) -> MotionResult:
    import robots
    from dataset_tools.clips.mcap_io import _version
    from dataset_tools.logs.log_to_clips import output_paths
    from dataset_tools.retarget.kinematics import RobotKinematics

    opts = options or MotionOptions()
    path, out = Path(path), Path(out)
    fmt = fmt or opts.format
    if fmt not in MOTION_FORMATS:
        raise InputError(f"unknown motion format '{fmt}' (known: {', '.join(MOTION_FORMATS)})", path)
    spec = robots.load(opts.robot)
    if fmt == "keypoints2d":
        source, fit = _read_2d(path, opts), _monocular
        params = {"camera": opts.camera}
    else:
        if opts.mapping is None:
            raise InputError("a 3D motion source needs --mapping SKELETON.toml (which points are hips, knees, feet)", path)
        from dataset_tools.retarget.skeleton_map import load_skeleton_map

        smap = load_skeleton_map(opts.mapping, spec.leg_names)
        if smap.robot and smap.robot != spec.name:
            raise InputError(f"skeleton map is for robot '{smap.robot}', converting for '{spec.name}'", opts.mapping)
        source = read_3d(path, fmt, smap, opts.fps_in)
        fit = _retarget_fn(smap)
        params = {}
    params |= {"robot": spec.name, "fps_in": opts.fps_in, "config": asdict(opts.config),
               "segments": [[s.start_s, s.end_s, s.skill] for s in opts.segments]}
    segments = opts.segments or (None,)
    kin = RobotKinematics(spec)
    pieces = []
    for seg in segments:
        part = source if seg is None else _cut(source, seg, path)
        result, steps = fit(part, spec, opts, path)
        metrics = compute_metrics(result, spec, kin, opts.thresholds)
        quality = check_metrics(metrics, opts.thresholds)
        rng = None if seg is None else (seg.start_s, seg.end_s)
        pieces.append(SimpleNamespace(skill=(seg.skill if seg is not None else None) or opts.skill,
                                      result=result, steps=steps, quality=quality, time_range=rng))
    targets = output_paths(out, path, pieces)
    clips = []
    for piece in pieces:
        r = piece.result
        meta = {
            "converter": CONVERTER, "converter_version": _version(),
            "source": source_provenance(path, fmt, params, piece.time_range) | {"processing": piece.steps},
            "quality": piece.quality.metrics | {"thresholds": asdict(opts.thresholds),
                                                "failures": piece.quality.failures},
        }
        if opts.licence:
            meta["licence"] = opts.licence
        t_ns = np.round(r.t * 1e9).astype(np.int64)
        clip = Clip(spec.name, spec.joint_names, opts.config.fps, t_ns, r.q, r.base_quat_xyzw,
                    skill=piece.skill, meta=meta)
        clips.append(clip)

    def quality_failure(i: int) -> str | None:
        failures = pieces[i].quality.failures
        return f"quality thresholds broken: {'; '.join(failures)}" if failures else None

    reports = write_validated_clips(clips, targets, path, force=opts.force, refuse=quality_failure,
                                    link_tf=opts.link_tf)
    return MotionResult(targets, clips, [p.quality for p in pieces], reports)


def _retarget_fn(smap):
    def fit(seq, spec, opts, path):
        from dataclasses import replace

        from dataset_tools.retarget.pipeline import retarget

        # The joint-speed stage aims at the quality gate's limit.
        speed = replace(opts.config.speed, limit_radps=opts.thresholds.max_joint_speed_radps)
        res = retarget(seq, smap, spec, replace(opts.config, speed=speed), path)
        return res, res.steps
    return fit


def _read_2d(path: Path, opts: MotionOptions):
    from dataset_tools.retarget.keypoints import Keypoints2D
    from dataset_tools.vision.keypoint_files import read_keypoints

    if opts.camera is None:
        raise InputError("2D keypoints need --camera CALIBRATION.toml[:NAME] (the monocular fit)", path)
    if path.suffix.lower() == ".npz":
        return Keypoints2D.load(path)
    return read_keypoints(path, fps=opts.fps_in)


def parse_camera(spec: str):
    """``CALIBRATION.toml[:NAME]`` -> CameraModel (NAME may be left out when the file has one camera)."""
    from dataset_tools.vision.cameras import read_calibration

    file, _, name = spec.partition(":") if not Path(spec).exists() else (spec, "", "")
    cams = read_calibration(file)
    if not name:
        if len(cams) != 1:
            raise InputError(f"calibration has cameras {', '.join(cams.names)}: name one as {file}:NAME", file)
        return cams[cams.names[0]]
    return cams[name]


def _monocular(kp, spec, opts, path):
    from dataset_tools.retarget.monocular import MonocularConfig, fit_monocular, load_point_map

    cam = parse_camera(opts.camera)
    points = load_point_map(opts.mapping, spec) if opts.mapping else None
    res = fit_monocular(kp, cam, spec, points=points, config=MonocularConfig(fps=opts.config.fps), path=path)
    return res, res.steps
