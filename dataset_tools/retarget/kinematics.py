"""Pinocchio kinematics of a floating-base robot for retargeting: feet, hips, knees over time.

``RobotKinematics`` wraps ``robot.pinocchio_model()`` (q = [x y z qx qy qz qw, joints]); the
retargeting stages, the metrics, the whole-body IK and the monocular fit all use it, so every
position comes from the same model.
"""

from __future__ import annotations

import numpy as np

from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.rotations import matrix_to_quat, quat_to_matrix

__all__ = ["RobotKinematics", "matrix_to_quat", "quat_to_matrix"]


class RobotKinematics:
    def __init__(self, robot):
        import pinocchio as pin

        self.robot = robot
        self.model = robot.pinocchio_model()
        self.data = self.model.createData()
        self.foot_ids = [self.model.getFrameId(f) for f in robot.foot_frames]
        self.hfe_ids = [self.model.getJointId(f"{leg}_HFE") for leg in robot.leg_names]
        self.kfe_ids = [self.model.getJointId(f"{leg}_KFE") for leg in robot.leg_names]
        # (L, 3) m: HFE origins in the base frame (fixed: the hips are attached to the base).
        self.hips_base = np.array([self.model.jointPlacements[j].translation for j in self.hfe_ids])
        self.pin = pin

    def q_pin(self, base_pos: np.ndarray, quat_xyzw: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(T, nq) Pinocchio configurations."""
        return np.concatenate([base_pos, quat_xyzw / np.linalg.norm(quat_xyzw, axis=1, keepdims=True), q], axis=1)

    def points(self, base_pos: np.ndarray, quat_xyzw: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
        """World positions (T, L, 3) m of 'hip' (HFE), 'knee' (KFE) and 'foot' (foot frame) per leg."""
        pin = self.pin
        qs = self.q_pin(base_pos, quat_xyzw, q)
        out = {k: np.empty((len(qs), len(self.foot_ids), 3)) for k in ("hip", "knee", "foot")}
        for t, qt in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, qt)
            for i, (fid, h, k) in enumerate(zip(self.foot_ids, self.hfe_ids, self.kfe_ids, strict=True)):
                out["hip"][t, i] = self.data.oMi[h].translation
                out["knee"][t, i] = self.data.oMi[k].translation
                out["foot"][t, i] = pin.updateFramePlacement(self.model, self.data, fid).translation
        return out

    def feet(self, base_pos: np.ndarray, quat_xyzw: np.ndarray, q: np.ndarray) -> np.ndarray:
        return self.points(base_pos, quat_xyzw, q)["foot"]


def robot_keypoints(robot, t: np.ndarray, base_pos: np.ndarray, quat_xyzw: np.ndarray, q: np.ndarray) -> KeypointSeq:
    """Keypoints <leg>_HIP, <leg>_KNEE, <leg>_FOOT (m, world z up) of a robot motion, by Pinocchio
    forward kinematics: the ground truth of the round-trip tests (``skeleton_map.robot_keypoint_map``)."""
    pts = RobotKinematics(robot).points(base_pos, quat_xyzw, q)
    names, cols = [], []
    for role, key in (("HIP", "hip"), ("KNEE", "knee"), ("FOOT", "foot")):
        for i, leg in enumerate(robot.leg_names):
            names.append(f"{leg}_{role}")
            cols.append(pts[key][:, i])
    pos = np.stack(cols, axis=1)
    return KeypointSeq(tuple(names), t, pos, np.ones(pos.shape[:2]), {"format": "robot-fk"})
