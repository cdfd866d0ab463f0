"""Analytic inverse kinematics of a planar two-link leg (HFE + KFE about the same axis).

Each Solo8 leg turns both of its joints about the base's y axis, so the foot moves in the leg's
sagittal plane (a plane of constant base-frame y through the hip) and the leg has a closed-form
IK with two solutions that mirror the knee about the hip-foot line. The branch is a robot fact
(``RobotSpec.knee_branch``, the sign of KFE). A foot target off the leg's plane cannot be reached:
the solver uses its in-plane part and reports the lateral residual instead of hiding it; a target
out of reach (farther than the stretched leg or closer than the folded one) is met along the
hip-target line as well as the leg allows, and its reach residual is reported.

Geometry comes from the Pinocchio model (joint placements and foot frames), never from constants.

Rotation about y by angle a acts on the in-plane coordinates (x, z) as multiplication of the
complex number z + i x by exp(i a); the solver works in that form, so a leg whose links have x
offsets at the zero pose is handled as well (their angles appear as fixed offsets).

Usage::

    ik = LegIK.from_robot(robots.load("solo8"))
    res = ik.solve(feet_base)   # feet_base: (T, 4, 3) m, foot frames in the base frame
    res.q                       # (T, 8) rad, robot joint order
    res.lateral_residual        # (T, 4) m, signed distance of each target from its leg's plane
    res.reach_residual          # (T, 4) m, |hip-target| minus the distance the leg reaches
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlanarLeg:
    """One leg's geometry in the base frame at the zero pose (m), and its joints."""

    name: str  # e.g. "FL"
    foot_frame: str  # e.g. "FL_FOOT"
    hfe_index: int  # index of <leg>_HFE in the robot joint order
    kfe_index: int  # index of <leg>_KFE in the robot joint order
    hip: np.ndarray  # (3,) HFE axis origin in the base frame
    thigh: np.ndarray  # (3,) HFE origin -> KFE origin at HFE = 0 (base-aligned)
    shin: np.ndarray  # (3,) KFE origin -> foot frame at KFE = 0 (base-aligned)
    knee_branch: int  # +1 or -1: the sign of the knee bend (KFE for the Solo8) the solver returns

    @property
    def lateral_offset(self) -> float:
        """m: base-frame y of the foot relative to the hip; the same in every pose."""
        return float(self.thigh[1] + self.shin[1])

    @property
    def thigh_length(self) -> float:
        return float(np.hypot(self.thigh[0], self.thigh[2]))

    @property
    def shin_length(self) -> float:
        return float(np.hypot(self.shin[0], self.shin[2]))

    def _c(self, v: np.ndarray) -> complex:
        return complex(v[2], v[0])  # z + i x

    def foot_position(self, hfe: np.ndarray, kfe: np.ndarray) -> np.ndarray:
        """Forward kinematics: (..., 3) m, the foot frame in the base frame for HFE, KFE (..., ) rad."""
        hfe, kfe = np.asarray(hfe, dtype=float), np.asarray(kfe, dtype=float)
        c = self._c(self.thigh) * np.exp(1j * hfe) + self._c(self.shin) * np.exp(1j * (hfe + kfe))
        y = np.full(c.shape, self.hip[1] + self.lateral_offset)
        return np.stack([self.hip[0] + c.imag, y, self.hip[2] + c.real], axis=-1)

    def solve(self, foot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Foot targets (..., 3) m in the base frame -> (hfe, kfe, lateral residual, reach residual).

        hfe, kfe (...,) rad on this leg's knee branch, each in (-pi, pi]; lateral residual (...,) m =
        target y - the leg plane's y; reach residual (...,) m >= 0 where the in-plane target is out of
        reach (0 inside the workspace)."""
        foot = np.asarray(foot, dtype=float)
        rel = foot - self.hip
        target = rel[..., 2] + 1j * rel[..., 0]  # in-plane target, z + i x
        c1, c2 = self._c(self.thigh), self._c(self.shin)
        l1, l2 = abs(c1), abs(c2)
        dist = np.abs(target)
        reach = np.clip(dist, abs(l1 - l2), l1 + l2)
        cos_bend = np.clip((reach**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
        # Bend = angle between thigh and shin directions = kfe + (arg c2 - arg c1).
        offset = np.angle(c2) - np.angle(c1)
        kfe = self.knee_branch * np.arccos(cos_bend) - offset
        # exp(i hfe) (c1 + c2 exp(i kfe)) points along the target.
        leg = c1 + c2 * np.exp(1j * kfe)
        direction = np.where(dist > 0, target, 1.0 + 0j)
        hfe = np.angle(direction) - np.angle(leg)
        lateral = rel[..., 1] - self.lateral_offset
        return _wrap(hfe), _wrap(kfe), lateral, dist - reach


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (T, n) rad, robot joint order (joints of legs not solved keep their input value)
    lateral_residual: np.ndarray  # (T, legs) m, signed distance of each target from its leg plane
    reach_residual: np.ndarray  # (T, legs) m, 0 inside the workspace

    @property
    def max_lateral_residual(self) -> float:
        return float(np.abs(self.lateral_residual).max(initial=0.0))

    @property
    def max_reach_residual(self) -> float:
        return float(self.reach_residual.max(initial=0.0))


class LegIK:
    """The analytic IK of all legs of a robot whose legs are planar (``RobotSpec.leg_names``)."""

    def __init__(self, legs: tuple[PlanarLeg, ...], num_joints: int):
        self.legs = legs
        self.num_joints = num_joints

    @classmethod
    def from_robot(cls, robot) -> LegIK:
        """Leg geometry from ``robot.pinocchio_model()`` (a ``robots.RobotSpec``).

        Raises ValueError if a leg's HFE and KFE axes are not the base's y axis or its KFE is not
        the HFE's child (the planar-leg assumption)."""
        model = robot.pinocchio_model()
        legs = []
        for leg, foot, branch in zip(robot.leg_names, robot.foot_frames, robot.knee_branch, strict=True):
            hfe_name, kfe_name = f"{leg}_HFE", f"{leg}_KFE"
            hfe_id, kfe_id = model.getJointId(hfe_name), model.getJointId(kfe_name)
            frame = model.frames[model.getFrameId(foot)]
            if model.parents[kfe_id] != hfe_id or frame.parentJoint != kfe_id:
                raise ValueError(f"{robot.name}: leg {leg} is not a chain HFE -> KFE -> {foot}")
            for jid in (hfe_id, kfe_id):
                if model.joints[jid].shortname() != "JointModelRY":
                    raise ValueError(f"{robot.name}: joint {model.names[jid]} does not turn about y (planar leg IK)")
            hip_pl = model.jointPlacements[hfe_id]
            parent = model.parents[hfe_id]
            if parent != 1 or not np.allclose(hip_pl.rotation, np.eye(3)):
                raise ValueError(f"{robot.name}: {hfe_name} is not attached to the base with the base's axes")
            knee_pl = model.jointPlacements[kfe_id]
            if not (np.allclose(knee_pl.rotation, np.eye(3)) and np.allclose(frame.placement.rotation, np.eye(3))):
                raise ValueError(f"{robot.name}: leg {leg} links are rotated at the zero pose (planar leg IK)")
            legs.append(
                PlanarLeg(
                    name=leg,
                    foot_frame=foot,
                    hfe_index=robot.joint_names.index(hfe_name),
                    kfe_index=robot.joint_names.index(kfe_name),
                    hip=np.array(hip_pl.translation),
                    thigh=np.array(knee_pl.translation),
                    shin=np.array(frame.placement.translation),
                    knee_branch=int(branch),
                )
            )
        return cls(tuple(legs), robot.num_joints)

    def leg(self, name: str) -> PlanarLeg:
        for leg in self.legs:
            if leg.name == name:
                return leg
        raise KeyError(f"no leg '{name}' (legs: {', '.join(leg.name for leg in self.legs)})")

    def solve(
        self, feet_base: np.ndarray, q_init: np.ndarray | None = None, legs: tuple[str, ...] | None = None
    ) -> IKResult:
        """Joint angles for foot targets.

        feet_base: (T, L, 3) m, one target per leg in ``self.legs`` order, in the base frame.
        q_init: (T, n) rad, values for the joints of legs left out (default zeros).
        legs: names of the legs to solve (default all); the others' targets are ignored and their
        residuals are 0."""
        feet_base = np.asarray(feet_base, dtype=float)
        if feet_base.ndim != 3 or feet_base.shape[1:] != (len(self.legs), 3):
            raise ValueError(f"feet_base must have shape (T, {len(self.legs)}, 3), got {feet_base.shape}")
        T = feet_base.shape[0]
        q = np.zeros((T, self.num_joints)) if q_init is None else np.array(q_init, dtype=float, copy=True)
        if q.shape != (T, self.num_joints):
            raise ValueError(f"q_init must have shape ({T}, {self.num_joints}), got {q.shape}")
        lateral = np.zeros((T, len(self.legs)))
        reach = np.zeros((T, len(self.legs)))
        wanted = set(legs) if legs is not None else {leg.name for leg in self.legs}
        for k, leg in enumerate(self.legs):
            if leg.name not in wanted:
                continue
            hfe, kfe, lat, rr = leg.solve(feet_base[:, k])
            q[:, leg.hfe_index], q[:, leg.kfe_index] = hfe, kfe
            lateral[:, k], reach[:, k] = lat, rr
        return IKResult(q=q, lateral_residual=lateral, reach_residual=reach)

    def foot_positions(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics of every leg: (T, L, 3) m in the base frame for q (T, n) rad."""
        q = np.asarray(q, dtype=float)
        return np.stack([leg.foot_position(q[:, leg.hfe_index], q[:, leg.kfe_index]) for leg in self.legs], axis=1)
