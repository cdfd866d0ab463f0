"""Skeleton map: which source points play which role for the robot.

TOML format (names are the source's point names)::

    robot = "solo8"            # optional check
    units = "cm"               # source units: m, cm, mm, dm, in (required for BVH and point CSV)
    up = "y"                   # source up axis: z (default), y, x, -y, -z

    [body]                     # each entry: a point name or a list (their mean)
    front = ["b_LeftArm", "b_RightArm"]        # front of the body (sets the heading axis)
    rear = ["b_LeftLegUpper", "b_RightLegUpper"]
    left = ["b_LeftArm", "b_LeftLegUpper"]     # optional; default: the left legs' hips
    right = ["b_RightArm", "b_RightLegUpper"]  # optional; default: the right legs' hips

    [legs.FL]                  # one table per robot leg (robots.load(...).leg_names)
    hip = "b_LeftArm"          # optional when scale.mode = "fixed" (the robot's hip is used)
    knee = "b_LeftForeArm"     # optional (leg-length scale)
    foot = "Bip01_L_Finger0Nub"
    foot_offset = [0.0, -0.026, 0.0]   # optional, m in the base frame: foot = point + R offset

    [scale]
    mode = "height"            # height (default), leg_length, fixed
    value = 1.0                # the factor for mode = "fixed"

Every named point must exist in the source; a missing one is an error that lists them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dataset_tools.files import InputError, read_toml

ROLES = ("hip", "knee", "foot")
SCALE_MODES = ("height", "leg_length", "fixed")


@dataclass(frozen=True)
class LegMap:
    foot: tuple[str, ...]
    hip: tuple[str, ...] = ()
    knee: tuple[str, ...] = ()
    foot_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SkeletonMap:
    front: tuple[str, ...]
    rear: tuple[str, ...]
    legs: dict[str, LegMap]
    left: tuple[str, ...] = ()
    right: tuple[str, ...] = ()
    units: str | None = None
    up: str = "z"
    robot: str | None = None
    scale_mode: str = "height"
    scale_value: float = 1.0
    source: str = ""  # file name, for messages and provenance
    extra: dict = field(default_factory=dict)

    def point_names(self) -> set[str]:
        names = set(self.front) | set(self.rear) | set(self.left) | set(self.right)
        for leg in self.legs.values():
            names |= set(leg.foot) | set(leg.hip) | set(leg.knee)
        return names

    def check_points(self, available, path) -> None:
        """InputError naming every mapped point that the source lacks."""
        missing = sorted(self.point_names() - set(available))
        if missing:
            have = ", ".join(list(available)[:12]) + (" ..." if len(available) > 12 else "")
            raise InputError(f"skeleton map {self.source} names points the source lacks: {', '.join(missing)} "
                             f"(source has: {have})", path)

    def describe(self) -> dict:
        return {
            "file": self.source, "units": self.units, "up": self.up, "front": list(self.front),
            "rear": list(self.rear), "left": list(self.left), "right": list(self.right),
            "legs": {k: {"hip": list(v.hip), "knee": list(v.knee), "foot": list(v.foot),
                         "foot_offset": list(v.foot_offset)} for k, v in self.legs.items()},
            "scale": {"mode": self.scale_mode, "value": self.scale_value},
        }


def _names(value, where: str, path) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise InputError(f"{where} must be a point name or a list of names, got {value!r}", path)


def parse_skeleton_map(raw: dict, leg_names: tuple[str, ...], path) -> SkeletonMap:
    body = raw.get("body")
    if not isinstance(body, dict) or "front" not in body or "rear" not in body:
        raise InputError("skeleton map needs [body] front and rear", path)
    unknown = set(body) - {"front", "rear", "left", "right"}
    if unknown:
        raise InputError(f"[body]: unknown keys {sorted(unknown)}", path)
    legs_raw = raw.get("legs", {})
    missing = [leg for leg in leg_names if leg not in legs_raw]
    if missing or set(legs_raw) - set(leg_names):
        raise InputError(f"[legs.*] must name each robot leg once ({', '.join(leg_names)}); "
                         f"missing {missing}, unknown {sorted(set(legs_raw) - set(leg_names))}", path)
    legs = {}
    for leg in leg_names:
        entry = legs_raw[leg]
        bad = set(entry) - {*ROLES, "foot_offset"}
        if bad or "foot" not in entry:
            raise InputError(f"[legs.{leg}] needs 'foot' (optional hip, knee, foot_offset); unknown keys {sorted(bad)}", path)
        offset = entry.get("foot_offset", [0.0, 0.0, 0.0])
        if not (isinstance(offset, list) and len(offset) == 3 and all(isinstance(v, int | float) for v in offset)):
            raise InputError(f"[legs.{leg}] foot_offset must be three numbers (m, base frame)", path)
        legs[leg] = LegMap(
            foot=_names(entry["foot"], f"legs.{leg}.foot", path),
            hip=_names(entry["hip"], f"legs.{leg}.hip", path) if "hip" in entry else (),
            knee=_names(entry["knee"], f"legs.{leg}.knee", path) if "knee" in entry else (),
            foot_offset=tuple(float(v) for v in offset),
        )
    scale = raw.get("scale", {})
    mode = scale.get("mode", "height")
    if mode not in SCALE_MODES:
        raise InputError(f"[scale] mode '{mode}' unknown (known: {', '.join(SCALE_MODES)})", path)
    has_hips = all(leg.hip for leg in legs.values())
    if mode != "fixed" and not has_hips:
        raise InputError(f"[scale] mode '{mode}' needs a hip point for every leg (or mode = \"fixed\")", path)
    if mode == "leg_length" and not all(leg.knee for leg in legs.values()):
        raise InputError("[scale] mode 'leg_length' needs a knee point for every leg", path)
    value = float(scale.get("value", 1.0))
    if not value > 0:
        raise InputError(f"[scale] value must be positive, got {value}", path)
    left = _names(body["left"], "body.left", path) if "left" in body else ()
    right = _names(body["right"], "body.right", path) if "right" in body else ()
    if not (left and right) and not has_hips:
        raise InputError("[body] needs left and right points when the legs have no hip points", path)
    units = raw.get("units")
    return SkeletonMap(
        front=_names(body["front"], "body.front", path), rear=_names(body["rear"], "body.rear", path),
        legs=legs, left=left, right=right, units=units, up=str(raw.get("up", "z")), robot=raw.get("robot"),
        scale_mode=mode, scale_value=value, source=Path(path).name if path is not None else "",
    )


def load_skeleton_map(path: str | Path, leg_names: tuple[str, ...]) -> SkeletonMap:
    path = Path(path)
    raw = read_toml(path, "skeleton map")
    return parse_skeleton_map(raw, leg_names, path)


def robot_keypoint_map(robot, with_knees: bool = True) -> SkeletonMap:
    """The map for keypoints named after the robot's own frames: <leg>_HIP (HFE origin),
    <leg>_KNEE (KFE origin), <leg>_FOOT (foot frame); metres, z up, scale 1 (see ``robot_keypoints``)."""
    legs = {leg: LegMap(foot=(f"{leg}_FOOT",), hip=(f"{leg}_HIP",), knee=(f"{leg}_KNEE",) if with_knees else ())
            for leg in robot.leg_names}
    front = tuple(f"{leg}_HIP" for leg in robot.leg_names if leg.startswith("F"))
    rear = tuple(f"{leg}_HIP" for leg in robot.leg_names if leg.startswith("H"))
    return SkeletonMap(front=front, rear=rear, legs=legs, units="m", up="z", robot=robot.name,
                       scale_mode="fixed", scale_value=1.0, source="<robot keypoints>")
