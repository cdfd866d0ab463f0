"""Skeleton maps and a Solo8 trot with known ground truth, shared by the retargeting tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import robots
from dataset_tools.retarget.leg_ik import LegIK

SOLO = robots.load("solo8")


@dataclass
class Trot:
    t: np.ndarray  # (T,) s
    base: np.ndarray  # (T, 3) m, level base (identity orientation)
    feet: np.ndarray  # (T, 4, 3) m, world
    stance: np.ndarray  # (T, 4) bool
    q: np.ndarray  # (T, 8) rad


def trot(period=0.3, stride=0.26, lift=0.1, duration=2.0, fps=200.0, height=0.24) -> Trot:
    """Diagonal pairs in stance half the period with their feet fixed on the ground, the base at
    constant speed (a stride per stance), swing feet on a half-sine arc."""
    leg_ik = LegIK.from_robot(SOLO)
    t = np.arange(int(duration * fps)) / fps
    v = stride / (period / 2)
    base = np.c_[v * t, np.zeros_like(t), np.full_like(t, height)]
    feet = np.empty((len(t), 4, 3))
    stance = np.empty((len(t), 4), bool)
    r = SOLO.foot_radius
    for k, (leg, phase0) in enumerate(zip(leg_ik.legs, (0.0, 0.5, 0.5, 0.0), strict=True)):
        ph = (t / period + phase0) % 1.0
        cycle = np.floor(t / period + phase0)
        swing = np.clip((ph - 0.5) / 0.5, 0, 1)
        # Each stance holds the foot where the hip passes at mid-stance.
        x_now = leg.hip[0] + v * (cycle + 0.25 - phase0) * period
        x_next = leg.hip[0] + v * (cycle + 1.25 - phase0) * period
        x = np.where(ph < 0.5, x_now, x_now + (x_next - x_now) * (1 - np.cos(np.pi * swing)) / 2)
        z = np.where(ph < 0.5, r, r + lift * np.sin(np.pi * swing))
        feet[:, k] = np.c_[x, np.full_like(x, leg.hip[1] + leg.lateral_offset), z]
        stance[:, k] = ph < 0.5
    q = leg_ik.solve(feet - base[:, None]).q
    return Trot(t, base, feet, stance, q)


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
