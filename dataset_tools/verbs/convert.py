"""``smsl-dataset convert INPUT -o OUT``: robot log (ROS 2 bag, CSV, NPZ), keyframe TOML, motion
capture (BVH, CSV of 3D points), keypoints (3D .npz; 2D with --camera) -> validated clips.

The input's kind comes from the source table (``dataset_tools.logs.sources``)."""

from __future__ import annotations

import argparse
import sys

from dataset_tools.files import InputError

# The input kinds of the source table (dataset_tools.logs.sources), by converter.
LOG_KINDS = ("rosbag", "csv", "npz")
MOTION_3D_KINDS = ("bvh", "points-csv", "keypoints3d")
MOTION_KINDS = (*MOTION_3D_KINDS, "keypoints2d")
KINDS = ("keyframes", *LOG_KINDS, *MOTION_KINDS)


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dataset_tools.logs.processing_config import ProcessingConfig

    d = ProcessingConfig()
    p = sub.add_parser(
        "convert",
        help="convert a robot log, keyframe file, motion capture or keypoints into validated clips",
        description="Convert one input into validated clips. The input's kind comes from its suffix and first "
        f"bytes (or --format): {', '.join(KINDS)}. Options are grouped by the kinds they apply to; an option "
        "given for an input kind it does not apply to is refused.",
    )
    _common_options(p)
    _clip_options(p, d)
    _log_options(p, d)
    _motion_options(p)
    p.set_defaults(func=run)


# Kind-specific options default to SUPPRESS: an option left out is absent from the parsed
# arguments, so that run() can tell a given option from a default and refuse one that does
# not apply; OPTION_DEFAULTS fills in the rest.
S = argparse.SUPPRESS


def _common_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("all input kinds")
    g.add_argument(
        "log",
        metavar="INPUT",
        help="bag folder, .mcap, .db3, log .csv/.npz; keyframes .toml; .bvh; 3D-point .csv; keypoint .npz/.csv/.h5",
    )
    g.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="clip file (.mcap) for one clip, else OUT_01.mcap ...; a folder when OUT has no .mcap suffix",
    )
    g.add_argument("--format", choices=KINDS, help="input kind, when the suffix and first bytes do not tell")
    g.add_argument("--no-link-tf", action="store_true",
                   help="leave the per-link transforms out of /tf (a viewer then needs robot_state_publisher)")



def _clip_options(p: argparse.ArgumentParser, d) -> None:
    """What every converted clip is: robot, mapping, rate, segments and labels."""
    g = _group(p, "every kind but keyframes (a keyframe file sets these itself)", (*LOG_KINDS, *MOTION_KINDS))
    g.add_argument("--robot", default=S, help="robot name (default solo8)")
    g.add_argument(
        "--mapping",
        metavar="TOML",
        default=S,
        help="logs: joint mapping (source names, sign, offset, deg/rad); motion capture and 3D keypoints: "
        "skeleton map (roles, units, up axis); 2D keypoints: point map (optional)",
    )
    g.add_argument("--rate", type=float, default=S, metavar="HZ", help=f"clip rate (default {d.fps:g} Hz)")
    g.add_argument(
        "--segment",
        action="append",
        default=S,
        metavar="A:B=SKILL",
        help="cut a clip from A to B s (from the input's first sample), labelled SKILL; repeatable",
    )
    g.add_argument("--skill", default=S, help="skill label of clips that no --segment labels")
    g.add_argument("--licence", default=S, help="licence of the data, stored in the clips")
    g.add_argument("--force", action="store_true", default=S,
                   help="write clips even when validation or quality checks fail")

    g = _group(p, "inputs without times (csv and npz logs, points-csv, 2D keypoint CSV)",
               ("csv", "npz", "points-csv", "keypoints2d"))
    g.add_argument("--fps", type=float, dest="fps_in", metavar="HZ", default=S,
                   help="sample rate of an input without a time column")



def _log_options(p: argparse.ArgumentParser, d) -> None:
    """Robot logs: where the joints are in the file, and how the log is cleaned."""
    g = _group(p, "ROS 2 bags", ("rosbag",))
    g.add_argument("--topic", default=S, help="sensor_msgs/JointState topic (needed when the bag has several)")
    g.add_argument("--orientation", default=S,
                   help="base orientation: auto (default: the Imu topic, else /tf to base_link), none, or a topic")

    g = _group(p, "CSV logs", ("csv",))
    g.add_argument("--time-column", default=S,
                   help="name of the time column (default: time, t, timestamp, stamp, *_ns)")

    g = _group(p, "robot logs: processing", LOG_KINDS)
    g.add_argument("--max-gap", type=float, default=S, metavar="S",
                   help=f"split the log at gaps longer than this (default {d.max_gap_s} s)")
    g.add_argument("--stale", type=float, default=S, metavar="S",
                   help=f"report identical readings for this long as stale (default {d.stale_s} s)")
    g.add_argument("--no-unwrap", action="store_true", default=S, help="do not undo 2 pi wrap-around")
    g.add_argument("--lowpass", type=float, metavar="HZ", default=S,
                   help="zero-phase Butterworth low-pass cut-off (default: none)")
    g.add_argument("--lowpass-order", type=int, default=S, help=f"filter order (default {d.lowpass_order})")
    g.add_argument("--no-trim", action="store_true", default=S, help="keep still stretches at the ends")
    g.add_argument("--still-tol", type=float, default=S, metavar="RAD",
                   help=f"still = every joint within this of the end frame (default {d.still_tol_rad} rad)")
    g.add_argument("--min-clip", type=float, default=S, metavar="S",
                   help=f"drop pieces shorter than this (default {d.min_clip_s} s)")



def _motion_options(p: argparse.ArgumentParser) -> None:
    """Motion capture and keypoints: retargeting and its quality gates."""
    g = _group(p, "3D motion retargeting (motion capture, 3D keypoints)", MOTION_3D_KINDS)
    g.add_argument("--ik", choices=("auto", "analytic", "body"), default=S,
                   help="analytic planar-leg IK or Pinocchio whole-body damped least squares; auto (default): "
                        "body when stance feet are locked, else analytic")
    g.add_argument("--lateral", choices=("auto", "relative", "plane", "absolute"), default=S,
                   help="sideways foot offsets: keep their variation (relative), drop them (plane), keep them "
                        "(absolute); auto (default): plane for legs without a sideways joint (Solo8), else relative")
    g.add_argument("--base-opt", choices=("off", "window", "clip"), default=S,
                   help="after the IK, re-solve the base trajectory with the stance feet held exactly (hard "
                        "constraints; base near its estimate and smooth; swing feet, ground and joint limits as "
                        "soft terms), over 1-s sliding windows or the whole clip; off (default)")
    g.add_argument("--smooth", choices=("savgol", "gaussian", "none"), default=S,
                   help="point smoothing (default savgol)")
    g.add_argument("--no-lock", action="store_true", default=S, help="do not lock stance feet to the ground")
    g.add_argument("--joint-speed", choices=("retime", "limit", "none"), default=S,
                   help="a peak joint speed above the quality limit: slow the whole clip down uniformly (retime, "
                        "default; the factor is reported and stored), rate-limit the fast frames (limit), or leave it")

    g = _group(p, "retargeted clips' quality (motion capture, keypoints)", MOTION_KINDS)
    g.add_argument("--quality", metavar="TOML", default=S,
                   help="quality thresholds (retarget.metrics.QualityThresholds fields)")

    g = _group(p, "2D keypoints (monocular fit)", ("keypoints2d",))
    g.add_argument("--camera", metavar="CAL.toml[:NAME]", default=S, help="the calibrated camera")


# Option (argparse dest) -> (its flag, the input kinds it applies to); filled by _group from the
# help groups, so that the help and the check cannot disagree.
APPLIES_TO: dict[str, tuple[str, tuple[str, ...]]] = {}
# Values of the options left out (the processing defaults come from ProcessingConfig in run()).
OPTION_DEFAULTS = {
    "robot": "solo8", "mapping": None, "segment": [], "skill": None, "licence": None, "force": False,
    "fps_in": None, "topic": None, "orientation": "auto", "time_column": None, "no_unwrap": False,
    "lowpass": None, "no_trim": False, "ik": "auto", "lateral": "auto", "smooth": "savgol", "no_lock": False,
    "quality": None, "camera": None, "joint_speed": "retime", "base_opt": "off",
}


class _KindGroup:
    """An argparse argument group whose options are recorded in APPLIES_TO with its kinds."""

    def __init__(self, group, kinds: tuple[str, ...]):
        self.group, self.kinds = group, kinds

    def add_argument(self, *names, **kwargs):
        action = self.group.add_argument(*names, **kwargs)
        APPLIES_TO[action.dest] = (action.option_strings[-1], self.kinds)
        return action


def _group(p: argparse.ArgumentParser, title: str, kinds: tuple[str, ...]) -> _KindGroup:
    return _KindGroup(p.add_argument_group(f"{title} [{', '.join(kinds)}]"), kinds)


def check_options_apply(args: argparse.Namespace, kind: str) -> None:
    """Refuse (InputError) the options given on the command line that do not apply to ``kind``."""
    given = [dest for dest in APPLIES_TO if dest in vars(args)]
    wrong = [dest for dest in given if kind not in APPLIES_TO[dest][1]]
    if wrong:
        names = ", ".join(APPLIES_TO[dest][0] for dest in wrong)
        raise InputError(f"{names} do{'es' if len(wrong) == 1 else ''} not apply to a {kind} input "
                         f"(see smsl-dataset convert --help for the options of each kind)", args.log)


def _with_defaults(args: argparse.Namespace) -> argparse.Namespace:
    from dataset_tools.logs.processing_config import ProcessingConfig

    d = ProcessingConfig()
    values = {**OPTION_DEFAULTS, "rate": d.fps, "max_gap": d.max_gap_s, "stale": d.stale_s,
              "lowpass_order": d.lowpass_order, "still_tol": d.still_tol_rad, "min_clip": d.min_clip_s}
    return argparse.Namespace(**(values | vars(args)))


def run(args: argparse.Namespace) -> int:
    from dataset_tools.logs.sources import find_reader

    reader = find_reader(args.log, args.format)
    check_options_apply(args, reader.name)
    args = _with_defaults(args)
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
    from dataset_tools.retarget.base_trajectory import BaseOptConfig
    from dataset_tools.retarget.metrics import QualityThresholds, format_metrics
    from dataset_tools.retarget.motion_to_clip import MotionOptions, convert_motion, load_thresholds
    from dataset_tools.retarget.pipeline import ContactConfig, IKConfig, RetargetConfig, SmoothConfig, SpeedConfig

    cfg = RetargetConfig(
        fps=args.rate,
        lateral=args.lateral,
        smooth=SmoothConfig(method=args.smooth),
        contact=replace(ContactConfig(), lock=not args.no_lock),
        ik=IKConfig(method=args.ik),
        base_opt=BaseOptConfig(mode=args.base_opt),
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
