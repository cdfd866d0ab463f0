"""Physical sanity checks of a robot model: does it stand under PD from its default pose?"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robots.spec import RobotSpec


@dataclass(frozen=True)
class StandingResult:
    seconds: float
    drop_height: float  # m, extra height above the standing height at the start
    min_height: float  # m, lowest base height after the first 0.5 s (landing transient excluded)
    max_height: float  # m, same window
    final_height: float  # m
    max_tilt_deg: float  # largest angle between the base z axis and the world z axis
    max_penetration: float  # m, deepest foot-floor penetration over the run
    finite: bool  # no NaN/Inf in the state at any step
    total_mass: float  # kg

    def summary(self) -> str:
        return (
            f"stood {self.seconds:g} s from {self.drop_height * 100:.0f} cm above stance: base height "
            f"{self.min_height:.3f}..{self.max_height:.3f} m (final {self.final_height:.3f}), "
            f"tilt <= {self.max_tilt_deg:.1f} deg, foot penetration <= {self.max_penetration * 1000:.1f} mm, "
            f"mass {self.total_mass:.3f} kg, {'finite' if self.finite else 'NaN/Inf'}"
        )


def simulate_standing(robot: RobotSpec, seconds: float = 5.0, drop_height: float = 0.0) -> StandingResult:
    """Hold the default pose with the PD actuators, starting ``drop_height`` above stance."""
    model = robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    data.qpos[2] += drop_height
    mujoco.mj_forward(model, data)
    n_steps = int(round(seconds / model.opt.timestep))
    settle = int(round(0.5 / model.opt.timestep))
    heights = np.empty(n_steps)
    tilt = np.empty(n_steps)
    penetration = 0.0
    finite = True
    for k in range(n_steps):
        mujoco.mj_step(model, data)
        heights[k] = data.qpos[2]
        tilt[k] = data.xmat[1].reshape(3, 3)[2, 2]  # body 1 = base: cos(tilt) = R_zz
        if data.ncon:
            penetration = max(penetration, -float(data.contact.dist[: data.ncon].min()))
        if not np.isfinite(data.qpos).all():
            finite = False
            break
    window = heights[settle : k + 1] if finite else heights[: k + 1]
    return StandingResult(
        seconds=seconds,
        drop_height=drop_height,
        min_height=float(window.min()),
        max_height=float(window.max()),
        final_height=float(heights[k]),
        max_tilt_deg=float(np.degrees(np.arccos(np.clip(tilt[: k + 1].min(), -1, 1)))),
        max_penetration=penetration,
        finite=finite,
        total_mass=float(model.body_mass.sum()),
    )
