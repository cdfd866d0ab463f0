"""Quaternions of NumPy arrays in x y z w order (as in clips, ROS and Pinocchio): the one module of
that convention. The trainer's batched torch helpers in w x y z order (MuJoCo's) are
``smsl_train.env.rotations``; the master-board bridge keeps its own one-line conversion because it
imports nothing from smsl."""

from __future__ import annotations

import numpy as np

# |sin pitch| beyond 1 - this is gimbal lock: pitch within 1e-3 deg of +-90 deg, where the 1e-9
# rounding of a clip's quaternion components moves roll and yaw by ~1e-4 rad.
_GIMBAL_LOCK = 1e-10


def roll_pitch_yaw(quat_xyzw: np.ndarray) -> np.ndarray:
    """(T, 3) rad: intrinsic Z-Y-X (yaw, pitch, roll) angles of (T, 4) x y z w quaternions, as
    roll about x, pitch about y, yaw about z (the ROS convention). Quaternions need not be unit.

    At pitch +-pi/2 (gimbal lock, e.g. a body standing nose up) only yaw - roll (pitch +pi/2) or
    yaw + roll (pitch -pi/2) is defined; there roll is reported as 0 and the rotation as yaw, rather
    than the roll and yaw of +-pi that the rounding noise of the other formulas would pick."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    sin_pitch = np.clip(2 * (w * y - z * x), -1.0, 1.0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(sin_pitch)
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    lock = np.abs(sin_pitch) > 1 - _GIMBAL_LOCK
    roll = np.where(lock, 0.0, roll)
    locked_yaw = 2 * np.arctan2(z, w)
    yaw = np.where(lock, np.pi - np.mod(np.pi - locked_yaw, 2 * np.pi), yaw)  # wrapped to (-pi, pi]
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """(T, 4) x y z w from (T, 3) roll, pitch, yaw (inverse of roll_pitch_yaw)."""
    r, p, y = (np.asarray(rpy, dtype=np.float64)[..., i] / 2 for i in range(3))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def quat_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """(T, 4) x y z w -> (T, 3, 3) rotation matrices (normalised first)."""
    q = np.asarray(quat_xyzw, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """(T, 3, 3) -> (T, 4) x y z w, w >= 0 on the first frame and sign-continuous after it."""
    import pinocchio as pin

    out = np.array([pin.Quaternion(np.asarray(r)).coeffs() for r in rot])  # coeffs: x y z w
    if out[0, 3] < 0:
        out[0] = -out[0]
    for k in range(1, len(out)):
        if out[k] @ out[k - 1] < 0:
            out[k] = -out[k]
    return out


def matrix_to_quat_vectorised(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions x y z w with w >= 0, all at once
    in NumPy (no sign continuity: ``matrix_to_quat`` gives that, one matrix at a time)."""
    m = np.asarray(rot, dtype=float)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    # The largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 decides which formula is well conditioned.
    cands = np.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=-1)
    pick = np.argmax(cands, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cands, pick[..., None], -1)[..., 0], 1e-300)) * 2  # 4 * the largest
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s21, s02, s10 = m[..., 2, 1] + m[..., 1, 2], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1]
    q = np.empty(m.shape[:-2] + (4,))
    for k, (x, y, z, w) in enumerate((
        (d21 / s, d02 / s, d10 / s, s / 4),
        (s / 4, s10 / s, s02 / s, d21 / s),
        (s10 / s, s / 4, s21 / s, d02 / s),
        (s02 / s, s21 / s, s / 4, d10 / s),
    )):
        sel = pick == k
        q[sel] = np.stack([x, y, z, w], axis=-1)[sel]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)
