"""Skeleton maps shared by the retargeting tests."""

from __future__ import annotations


def solo8_skeleton_map(units: str | None, up: str) -> str:
    """The Solo8's skeleton map TOML (points named after its own links, fixed scale 1) for
    keypoints in the given units (None: no units line) and up axis."""
    head = 'robot = "solo8"\n' + (f'units = "{units}"\n' if units is not None else "") + f'up = "{up}"\n'
    return head + """[body]
front = ["FL_HIP", "FR_HIP"]
rear = ["HL_HIP", "HR_HIP"]
[scale]
mode = "fixed"
value = 1.0
""" + "".join(f'[legs.{leg}]\nhip = "{leg}_HIP"\nknee = "{leg}_KNEE"\nfoot = "{leg}_FOOT"\n' for leg in ("FL", "FR", "HL", "HR"))
