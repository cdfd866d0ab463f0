"""``smsl-dataset convert INPUT -o OUT``: robot log (ROS 2 bag, CSV, NPZ), keyframe TOML, motion
capture (BVH, CSV of 3D points), keypoints (3D .npz; 2D with --camera) -> validated clips.

The input's kind comes from the source table (``dataset_tools.logs.sources``)."""

from __future__ import annotations

import argparse
import sys

from dataset_tools.files import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dataset_tools.logs.processing import ProcessingConfig

    d = ProcessingConfig()
    p = sub.add_parser(
        "convert",
        help="convert a robot log, keyframe file, motion capture or keypoints into validated clips",
    )
    p.add_argument(
        "log",
        metavar="INPUT",
        help="bag folder, .mcap, .db3, log .csv/.npz; keyframes .toml; .bvh; 3D-point .csv; keypoint .npz/.csv/.h5",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="clip file (.mcap) for one clip, else OUT_01.mcap ...; a folder when OUT has no .mcap suffix",
    )
    p.add_argument("--robot", default="solo8", help="robot name (default solo8)")
    p.add_argument(
        "--mapping",
        metavar="TOML",
        help="logs: joint mapping (source names, sign, offset, deg/rad); motion capture and 3D keypoints: "
        "skeleton map (roles, units, up axis); 2D keypoints: point map (optional)",
    )
    p.add_argument(
        "--format",
        help="input format, when the suffix does not tell (rosbag, csv, npz, keyframes, bvh, points-csv, "
        "keypoints3d, keypoints2d)",
    )
    p.add_argument("--topic", help="sensor_msgs/JointState topic of a bag (needed when it has several)")
    p.add_argument(
        "--orientation",
        default="auto",
        help="base orientation: auto (the Imu topic, else /tf to base_link), none, or a topic",
    )
    p.add_argument("--fps", type=float, dest="fps_in", metavar="HZ", help="sample rate of a log without a time column")
    p.add_argument("--time-column", help="name of the CSV time column (default: time, t, timestamp, stamp, *_ns)")
    p.add_argument("--rate", type=float, default=d.fps, metavar="HZ", help=f"clip rate (default {d.fps:g} Hz)")
    p.add_argument(
        "--max-gap",
        type=float,
        default=d.max_gap_s,
        metavar="S",
        help=f"split the log at gaps longer than this (default {d.max_gap_s} s)",
    )
    p.add_argument(
        "--stale",
        type=float,
        default=d.stale_s,
        metavar="S",
        help=f"report identical readings for this long as stale (default {d.stale_s} s)",
    )
    p.add_argument("--no-unwrap", action="store_true", help="do not undo 2 pi wrap-around")
    p.add_argument(
        "--lowpass", type=float, metavar="HZ", help="zero-phase Butterworth low-pass cut-off (default: none)"
    )
    p.add_argument(
        "--lowpass-order", type=int, default=d.lowpass_order, help=f"filter order (default {d.lowpass_order})"
    )
    p.add_argument("--no-trim", action="store_true", help="keep still stretches at the ends")
    p.add_argument(
        "--still-tol",
        type=float,
        default=d.still_tol_rad,
        metavar="RAD",
        help=f"still = every joint within this of the end frame (default {d.still_tol_rad} rad)",
    )
    p.add_argument(
        "--min-clip",
        type=float,
        default=d.min_clip_s,
        metavar="S",
        help=f"drop pieces shorter than this (default {d.min_clip_s} s)",
    )
    p.add_argument(
        "--segment",
        action="append",
        default=[],
        metavar="A:B=SKILL",
        help="cut a clip from A to B s (from the log's first sample), labelled SKILL; repeatable",
    )
    p.add_argument("--skill", help="skill label of clips that no --segment labels")
    p.add_argument("--licence", help="licence of the data, stored in the clips")
    p.add_argument("--force", action="store_true", help="write clips even when validation or quality checks fail")
    p.add_argument("--no-link-tf", action="store_true",
                   help="leave the per-link transforms out of /tf (a viewer then needs robot_state_publisher)")
    g = p.add_argument_group("retargeting (motion capture, keypoints)")
    g.add_argument("--camera", metavar="CAL.toml[:NAME]", help="2D keypoints: the calibrated camera (monocular fit)")
    g.add_argument("--ik", choices=("auto", "analytic", "body"), default="auto",
                   help="analytic planar-leg IK or Pinocchio whole-body damped least squares; auto (default): "
                        "body when stance feet are locked, else analytic")
    g.add_argument("--lateral", choices=("auto", "relative", "plane", "absolute"), default="auto",
                   help="sideways foot offsets: keep their variation (relative), drop them (plane), keep them "
                        "(absolute); auto (default): plane for legs without a sideways joint (Solo8), else relative")
    g.add_argument("--smooth", choices=("savgol", "gaussian", "none"), default="savgol", help="point smoothing")
    g.add_argument("--no-lock", action="store_true", help="do not lock stance feet to the ground")
    g.add_argument("--joint-speed", choices=("retime", "limit", "none"), default="retime",
                   help="a peak joint speed above the quality limit: slow the whole clip down uniformly (retime, "
                        "default; the factor is reported and stored), rate-limit the fast frames (limit), or leave it")
    g.add_argument("--quality", metavar="TOML", help="quality thresholds (retarget.metrics.QualityThresholds fields)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools.logs.sources import find_reader

    reader = find_reader(args.log, args.format)
    if reader.kind == "keyframes":
        return _run_keyframes(args)
    if reader.kind == "motion":
        return _run_motion(args, reader.name)
    return _run_log(args)


def _run_keyframes(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dataset_tools.keyframes import convert_keyframes

    out = Path(args.output)
    if out.suffix != ".mcap":
        out = out / f"{Path(args.log).stem}.mcap"
        out.parent.mkdir(parents=True, exist_ok=True)
    clip = convert_keyframes(args.log, out, link_tf=not args.no_link_tf)
    print(f"{out}: {clip.num_frames} frames, {clip.duration_s:.2f} s, {clip.skill} (keyframes)")
    return 0


def _run_motion(args: argparse.Namespace, fmt: str) -> int:
    from dataclasses import replace

    from dataset_tools.logs.processing import Segment
    from dataset_tools.retarget.metrics import QualityThresholds, format_metrics
    from dataset_tools.retarget.motion_to_clip import MotionOptions, convert_motion, load_thresholds
    from dataset_tools.retarget.pipeline import ContactConfig, IKConfig, RetargetConfig, SmoothConfig, SpeedConfig

    cfg = RetargetConfig(
        fps=args.rate,
        lateral=args.lateral,
        smooth=SmoothConfig(method=args.smooth),
        contact=replace(ContactConfig(), lock=not args.no_lock),
        ik=IKConfig(method=args.ik),
        speed=SpeedConfig(mode=args.joint_speed),
    )
    opts = MotionOptions(
        robot=args.robot,
        mapping=args.mapping,
        fps_in=args.fps_in,
        camera=args.camera,
        segments=tuple(Segment.parse(s) for s in args.segment),
        skill=args.skill,
        licence=args.licence,
        force=args.force,
        link_tf=not args.no_link_tf,
        config=cfg,
        thresholds=load_thresholds(args.quality) if args.quality else QualityThresholds(),
    )
    result = convert_motion(args.log, args.output, opts, fmt)
    for path, quality in zip(result.written, result.quality, strict=True):
        print(f"{path}: quality{' (thresholds broken: ' + '; '.join(quality.failures) + ')' if quality.failures else ''}")
        factor = quality.metrics.get("retime_factor", 1.0)
        if factor > 1.0:
            print(f"  retimed: slowed down uniformly by x{factor:.3f} so that the peak joint speed meets the limit "
                  f"({quality.metrics['peak_joint_speed_radps']:.1f} rad/s now)")
        print(format_metrics(quality.metrics))
    return 0


def _run_log(args: argparse.Namespace) -> int:
    from dataset_tools.clips.validate import ERROR, WARNING
    from dataset_tools.logs.log_to_clips import ConvertOptions, convert_log
    from dataset_tools.logs.processing import ProcessingConfig, Segment

    if args.lowpass_order < 1:
        raise InputError("--lowpass-order must be at least 1")
    cfg = ProcessingConfig(
        fps=args.rate,
        max_gap_s=args.max_gap,
        stale_s=args.stale,
        unwrap=not args.no_unwrap,
        lowpass_hz=args.lowpass,
        lowpass_order=args.lowpass_order,
        trim_still=not args.no_trim,
        still_tol_rad=args.still_tol,
        min_clip_s=args.min_clip,
        segments=tuple(Segment.parse(s) for s in args.segment),
    )
    opts = ConvertOptions(
        robot=args.robot,
        mapping=args.mapping,
        format=args.format,
        topic=args.topic,
        orientation=args.orientation,
        fps_in=args.fps_in,
        time_column=args.time_column,
        processing=cfg,
        skill=args.skill,
        licence=args.licence,
        force=args.force,
        link_tf=not args.no_link_tf,
    )
    result = convert_log(args.log, args.output, opts)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    for path, report in zip(result.written, result.reports, strict=True):
        ne, nw = report.count(ERROR), report.count(WARNING)
        ids = ", ".join(sorted({f.id for f in report.findings}))
        print(
            f"{path}: {report.frames} frames, {report.duration_s:.2f} s"
            + (f"; {ne} errors, {nw} warnings ({ids})" if ne or nw else "")
        )
    return 0
