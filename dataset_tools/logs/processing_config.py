"""The settings of the log processing chain (logs/processing.py), apart from its numerics, so that
the CLI's parser reads their defaults without loading numpy."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from dataset_tools.files import InputError


@dataclass(frozen=True)
class Segment:
    start_s: float  # from the log's first sample
    end_s: float
    skill: str | None = None

    @classmethod
    def parse(cls, text: str) -> Segment:
        """``A:B=skill`` or ``A:B`` (seconds from the log's first sample)."""
        m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*:\s*([-+0-9.eE]+)\s*(?:=\s*([\w.-]+))?\s*", text)
        if not m:
            raise InputError(f"segment '{text}' is not START:END=skill (seconds, e.g. 12.0:20.5=trot)")
        a, b = float(m.group(1)), float(m.group(2))
        if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
            raise InputError(f"segment '{text}': need 0 <= START < END")
        return cls(a, b, m.group(3))


@dataclass(frozen=True)
class ProcessingConfig:
    fps: float = 50.0  # clip rate, Hz: the policy rate (paper: 50 Hz control; sim dt 0.005 s x 4 substeps)
    max_gap_s: float = 0.1  # a longer gap splits the log (5 clip frames: longer is not bridged by a straight line)
    stale_s: float = 0.5  # bit-identical readings for this long are reported as a stale run (a frozen sensor)
    unwrap: bool = True  # undo 2 pi encoder wrap-around (np.unwrap per joint)
    lowpass_hz: float | None = None  # zero-phase Butterworth cut-off; None: no filter
    lowpass_order: int = 4  # Butterworth order (filtfilt doubles it)
    trim_still: bool = True  # drop still stretches at the ends of each piece (not with segments)
    still_tol_rad: float = 0.01  # a frame within 0.01 rad (0.6 deg) of the end frame on every joint is still
    min_clip_s: float = 1.0  # shorter pieces are dropped (validate: clips under 1 s carry little motion)
    segments: tuple[Segment, ...] = ()
