"""The 180-degree turn of a symmetric checkerboard (9 x 7, 8 x 6 squares), settled across views.

One image of such a board gives its corner order only up to a turn by 180 degrees about the
board's normal (``Board.symmetric``). Intrinsics do not care (each view's board pose absorbs
the turn), but two cameras' views of the same instant must agree on it, or their relative pose
is off by the turn. Two steps, on the detections and the board poses of the intrinsics:

1. ``follow_own_views``: in key order, a view takes the order whose board rotation lies nearer
   the camera's previous view (a board held in front of a camera turns little between frames).
2. ``align_to_placed``: before a camera joins the extrinsics, each of its views shared with
   cameras already placed proposes the camera's pose in the reference frame with and without
   the turn; the pose most views agree with wins, and each view takes the order that agrees
   with it. A view that agrees in neither order is unresolved: left out of the extrinsics and
   named in a warning.
"""

from __future__ import annotations

import numpy as np

from dataset_tools.vision.boards import Board, BoardDetection
from dataset_tools.vision.cameras import rodrigues, rotation_angle_deg, rotation_vector

AGREE_DEG = 10.0  # per-view board poses agree within ~1 degree; a wrong turn is off by 180
AGREE_BOARD_FRACTION = 0.25  # translation tolerance, in board diagonals


def _pose(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rodrigues(rvec)
    t[:3, 3] = tvec
    return t


def turn_view(views, intr, key: str, board: Board) -> None:
    """Relabel one view's corners as the board turned by 180 degrees, and its board pose with them."""
    det = views.detections[key]
    views.detections[key] = BoardDetection(board.turned_ids()[det.ids], det.xy)
    rvec, tvec = intr.board_poses[key]
    t = _pose(rvec, tvec) @ board.turn_transform()
    intr.board_poses[key] = (rotation_vector(t[:3, :3]), t[:3, 3].copy())


def follow_own_views(views, intr, board: Board, margin_deg: float = 30.0) -> list[str]:
    """Turn the views (in key order) whose turned board rotation is nearer the previous view's by
    more than ``margin_deg``. Returns the keys turned."""
    turned = []
    prev = None
    flip = board.turn_transform()[:3, :3]
    for key in sorted(intr.board_poses):
        rot = rodrigues(intr.board_poses[key][0])
        if prev is not None and rotation_angle_deg(prev, rot @ flip) + margin_deg < rotation_angle_deg(prev, rot):
            turn_view(views, intr, key, board)
            turned.append(key)
            rot = rot @ flip
        prev = rot
    return turned


def _close(a: np.ndarray, b: np.ndarray, tol_m: float) -> bool:
    return rotation_angle_deg(a[:3, :3], b[:3, :3]) < AGREE_DEG and np.linalg.norm(a[:3, 3] - b[:3, 3]) < tol_m


def align_to_placed(views, intr, placed: dict[str, tuple[object, np.ndarray]], board: Board,
                    keys: list[str]) -> tuple[list[str], list[str]]:
    """Settle the turn of camera ``views.name``'s views ``keys`` against the cameras already placed.

    placed: name -> (its IntrinsicResult, its 4x4 camera-from-reference pose). Returns (keys
    turned, keys unresolved).
    """
    ref_board = {}
    for key in keys:
        for p_intr, cam_from_ref in placed.values():
            if key in p_intr.board_poses:
                ref_board[key] = np.linalg.inv(cam_from_ref) @ _pose(*p_intr.board_poses[key])
                break
    flip = board.turn_transform()
    proposals = {}
    for key, board_in_ref in ref_board.items():
        cam_board = _pose(*intr.board_poses[key])
        inv = np.linalg.inv(board_in_ref)
        proposals[key] = (cam_board @ inv, cam_board @ flip @ inv)
    if not proposals:
        return [], []
    cols, rows = board.inner
    tol_m = AGREE_BOARD_FRACTION * board.square * float(np.hypot(cols + 1, rows + 1))
    candidates = [c for pair in proposals.values() for c in pair]
    support = [sum(any(_close(c, p, tol_m) for p in pair) for pair in proposals.values()) for c in candidates]
    best = candidates[int(np.argmax(support))]
    turned, unresolved = [], []
    for key, (plain, turned_pose) in proposals.items():
        if _close(plain, best, tol_m):
            continue
        if _close(turned_pose, best, tol_m):
            turn_view(views, intr, key, board)
            turned.append(key)
        else:
            unresolved.append(key)
    return turned, unresolved
