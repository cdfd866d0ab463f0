"""The runtime's safety layer, on in every mode (dry run included: it decides what would be sent).

Per cycle: the policy's action is clipped like the env clips it, rate-limited against the last
applied action, turned into a PD target and clamped into the robot's training joint limits
(robots/<robot>.toml, the range MuJoCo's actuators clamp the same targets into in training). The
torque limit of the same file travels with every PD line ("tau_max"): the torque is computed and
clamped where the encoders are read, by the bridge at the board's rate (and by sim-robot).
Damping (torque = -kd_damp x joint velocity) latches on: no sensor line for ``watchdog_cycles``
cycles, a tilt outside the training episode's orientation limits, or a stop (Ctrl-C, SIGTERM).
Before the policy takes over, the target moves slowly from the measured pose to the default pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyConfig:
    # Largest change of the PD target per second, rad/s: 1 rad per 20 ms cycle, below the Solo8
    # driver's 80 rad/s velocity limit (robots/solo8.toml) and above what a trot needs (DOMAIN.md:
    # expert clips move joints at most ~15 rad/s).
    max_target_rate: float = 50.0
    watchdog_cycles: int = 3  # no sensor line for this many cycles -> damping
    # Tilt limits, rad: the training episode's (env.config.OrientationLimits); a state beyond them
    # ends every training episode, so the policy has never acted there.
    max_roll: float = 1.0
    min_pitch: float = -1.0
    max_pitch: float = 2.2
    damping_kd: float = 0.2  # N m s/rad in damping: 2 x the training kd, a slow sink under gravity
    startup_s: float = 2.0  # s from the measured pose to the default pose before the policy starts
    stop_damping_s: float = 0.5  # s of damping lines sent on a stop before the runtime exits


class Safety:
    """Turns actions into safe targets and decides when to damp. Arrays are in robot joint order."""

    def __init__(self, cfg: SafetyConfig, default_pose, lower, upper, action_scale: float, action_clip: float,
                 dt: float):
        self.cfg = cfg
        self.default_pose = np.asarray(default_pose, dtype=np.float64)
        self.lower, self.upper = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
        self.action_scale, self.action_clip, self.dt = action_scale, action_clip, dt
        self.max_action_step = cfg.max_target_rate * dt / action_scale
        self.missed = 0
        self.damping_reason: str | None = None

    # --- targets ---
    def action(self, raw: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, bool]:
        """(the applied action, whether the rate limit changed it). NaN -> 0 and the clip as in
        the env's step; then at most max_action_step from the last applied action."""
        a = np.clip(np.nan_to_num(np.asarray(raw, np.float64), nan=0.0), -self.action_clip, self.action_clip)
        limited = np.clip(a, last - self.max_action_step, last + self.max_action_step)
        return limited, bool(np.any(limited != a))

    def target(self, action: np.ndarray) -> np.ndarray:
        return np.clip(self.default_pose + self.action_scale * action, self.lower, self.upper)

    def startup_target(self, start_pose: np.ndarray, t: float) -> np.ndarray:
        """Smoothstep from the measured pose to the default pose over startup_s."""
        u = 1.0 if self.cfg.startup_s <= 0 else min(max(t / self.cfg.startup_s, 0.0), 1.0)
        s = u * u * (3 - 2 * u)
        return np.clip((1 - s) * start_pose + s * self.default_pose, self.lower, self.upper)

    # --- damping triggers (latched) ---
    def sensor_cycle(self, received: bool) -> None:
        self.missed = 0 if received else self.missed + 1
        if self.missed >= self.cfg.watchdog_cycles:
            self.damp(f"watchdog: no sensor line for {self.missed} cycles")

    def check_tilt(self, pitch: float, roll: float) -> None:
        if abs(roll) > self.cfg.max_roll or not self.cfg.min_pitch <= pitch <= self.cfg.max_pitch:
            self.damp(f"tilt: pitch {pitch:.2f} rad, roll {roll:.2f} rad outside the limits")

    def damp(self, reason: str) -> None:
        if self.damping_reason is None:
            self.damping_reason = reason

    @property
    def damping(self) -> bool:
        return self.damping_reason is not None
