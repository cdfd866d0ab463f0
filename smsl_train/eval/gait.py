"""Gait statistics of a rollout, per commanded skill: is the robot upright, which feet carry it,
and does it step (the evidence behind "walks on its hind legs" that velocity alone cannot give:
a robot can also slide, hop with both feet or shuffle on one).

Counted over the steady steps of living agents (outside the settle window after the start and
the switch, as velocity tracking):
- upright_fraction: nose-up pitch >= ``min_pitch`` and both front feet at least
  ``min_front_feet`` above the ground;
- duty_factor per foot [FL, FR, HL, HR]: fraction of steps in ground contact;
- touchdowns_per_s per foot: steps where the foot lands (no contact -> contact, both steps
  counted) per second of counted time;
- pattern_fraction: fraction of steps whose four contacts equal each of the skill's gait
  patterns (the env's ``quad_gaits`` / ``biped_gaits``: the diagonal pairs, the single hind feet);
- phase_switches_per_s: changes from one of those patterns to another, steps matching none in
  between (double support, flight) neither ending nor starting a phase: the transitions the gait
  reward (eq. 9) pays for. A walking biped alternates HL-only and HR-only support.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smsl_train.eval.rollout import Rollout

FEET = ("FL", "FR", "HL", "HR")


@dataclass(frozen=True)
class GaitStats:
    skill: str
    agent_steps: int  # steps counted, all agents together
    upright_fraction: float
    duty_factor: tuple[float, ...]  # per foot, FEET order
    touchdowns_per_s: tuple[float, ...]  # per foot
    patterns: tuple[tuple[bool, ...], ...]  # the skill's gait patterns, contacts in FEET order
    pattern_fraction: tuple[float, ...]  # per pattern
    phase_switches_per_s: float

    def to_json(self) -> dict:
        return {
            "agent_steps": self.agent_steps,
            "upright_fraction": self.upright_fraction,
            "duty_factor": dict(zip(FEET, self.duty_factor, strict=True)),
            "touchdowns_per_s": dict(zip(FEET, self.touchdowns_per_s, strict=True)),
            "pattern_fraction": {pattern_name(p): f for p, f in zip(self.patterns, self.pattern_fraction, strict=True)},
            "phase_switches_per_s": self.phase_switches_per_s,
        }


def pattern_name(pattern: Sequence[bool]) -> str:
    """'HL' for [F, F, T, F]: the feet in contact, '+'-joined ('none' for a flight phase)."""
    return "+".join(f for f, c in zip(FEET, pattern, strict=True) if c) or "none"


def gait_statistics(ro: Rollout, steady: np.ndarray, patterns: Sequence[Sequence[Sequence[bool]]],
                    skills: Sequence[str], dt: float, min_pitch: float, min_front_feet: float) -> dict[str, GaitStats]:
    """Per skill name: the statistics above. ``steady`` (T,) bool marks the steps to count;
    ``patterns[s]`` are skill s's gait patterns; dt is the policy period (s)."""
    contact = ro.foot_contact  # (N, T, 4)
    upright = upright_steps(ro, min_pitch, min_front_feet)
    out = {}
    for s, name in enumerate(skills):
        mask = ro.alive & steady[None] & (ro.skill == s)  # (N, T)
        both = mask[:, 1:] & mask[:, :-1]
        seconds = max(int(mask.sum()), 1) * dt
        landed = contact[:, 1:] & ~contact[:, :-1] & both[..., None]
        pats = np.asarray(patterns[s], dtype=bool)  # (K, 4)
        which = np.full(contact.shape[:2], -1)
        for k, p in enumerate(pats):
            which[(contact == p).all(-1)] = k
        n = int(mask.sum())
        out[name] = GaitStats(
            skill=name,
            agent_steps=n,
            upright_fraction=_share(upright, mask),
            duty_factor=tuple(_share(contact[..., f], mask) for f in range(4)),
            touchdowns_per_s=tuple(float(landed[..., f].sum()) / seconds for f in range(4)),
            patterns=tuple(tuple(bool(c) for c in p) for p in pats),
            pattern_fraction=tuple(_share(which == k, mask) for k in range(len(pats))),
            phase_switches_per_s=_phase_switches(which, mask) / seconds,
        )
    return out


def upright_steps(ro: Rollout, min_pitch: float, min_front_feet: float) -> np.ndarray:
    """(N, T) bool: nose-up pitch >= min_pitch and both front feet >= min_front_feet up."""
    return (ro.pitch >= min_pitch) & (ro.foot_height[:, :, :2].min(-1) >= min_front_feet)


def _share(flag: np.ndarray, mask: np.ndarray) -> float:
    return float((flag & mask).sum() / mask.sum()) if mask.any() else float("nan")


def _phase_switches(which: np.ndarray, mask: np.ndarray) -> int:
    """Changes between patterns (which >= 0) inside each agent's counted steps; a step outside
    them forgets the phase."""
    last = np.full(which.shape[0], -1)
    count = 0
    for t in range(which.shape[1]):
        cur, m = which[:, t], mask[:, t]
        count += int(((cur >= 0) & (last >= 0) & (cur != last) & m).sum())
        last = np.where(~m, -1, np.where(cur >= 0, cur, last))
    return count
