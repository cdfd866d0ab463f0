"""Calibration boards: what they look like (an image to print or render) and where their corners are.

Board frame (OpenCV's): origin at the first inner corner, x along the columns, y along the rows
(down the printed image), z into the board (away from a viewer who faces it). Corner ids run
row by row: id = row * columns + column. On a checkerboard the first inner corner is the one
next to the dark corner square (square (0, 0) is dark). Where the counts of columns and rows of
squares differ in parity (10 x 7) the opposite corner square is light, which tells the two ends
of the grid apart in every image. Where they do not (9 x 7, 8 x 6) the board looks the same
turned by 180 degrees (``Board.symmetric``): one image gives the corner order up to that turn
(``detect`` picks the order whose first corner lies nearer the image's top-left) and
``board_turns`` settles it from the other cameras' views of the same instant.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np


@cache
def aruco_dictionaries() -> dict[str, str]:
    """Every predefined ArUco/AprilTag dictionary of the installed OpenCV: our name (OpenCV's
    without ``DICT_``, lower case: ``4x4_1000``, ``apriltag_36h11``, ``aruco_original``) -> OpenCV's."""
    import cv2

    names = [n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int)]
    return {n[len("DICT_"):].lower(): n for n in sorted(names, key=lambda n: getattr(cv2.aruco, n))}


def dictionary_name(name: str) -> str:
    """Our name of a dictionary given in any case, with or without ``DICT_`` (ValueError if unknown)."""
    key = str(name).strip().lower()
    key = key[len("dict_"):] if key.startswith("dict_") else key
    if key not in aruco_dictionaries():
        raise ValueError(f"unknown ArUco dictionary '{name}' (known: {', '.join(aruco_dictionaries())})")
    return key


def aruco_dictionary(name: str):
    import cv2

    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, aruco_dictionaries()[dictionary_name(name)]))


@dataclass(frozen=True)
class BoardDetection:
    """Corners of a board found in one image: ids (N,) into ``Board.object_points()``, xy (N, 2) px."""

    ids: np.ndarray
    xy: np.ndarray


@dataclass(frozen=True)
class Board:
    """A checkerboard (``kind="checkerboard"``) or ChArUco board (``kind="charuco"``).

    squares: (columns, rows) of squares; square: side, m; marker: ArUco side on a ChArUco board, m.
    The inner-corner grid is (columns - 1) x (rows - 1).
    """

    kind: str = "checkerboard"
    squares: tuple[int, int] = (10, 7)
    square: float = 0.04
    marker: float = 0.03
    dictionary: str = "4x4_50"

    def __post_init__(self):
        if self.kind not in ("checkerboard", "charuco"):
            raise ValueError(f"unknown board kind '{self.kind}' (checkerboard or charuco)")
        if len(self.squares) != 2 or min(self.squares) < 3:
            raise ValueError(f"a board needs at least 3 x 3 squares, got {' x '.join(map(str, self.squares))}")
        if not self.square > 0:
            raise ValueError(f"board square side must be positive, got {self.square}")
        if self.kind == "checkerboard" and self.squares[0] == self.squares[1]:
            raise ValueError(
                f"checkerboard {self.squares[0]} x {self.squares[1]} squares looks the same turned by 90 degrees: "
                "use different counts of columns and rows (e.g. 10 x 7)"
            )
        if self.kind == "charuco":
            if not 0 < self.marker < self.square:
                raise ValueError(f"ChArUco marker side {self.marker} must lie in (0, square {self.square})")
            object.__setattr__(self, "dictionary", dictionary_name(self.dictionary))
            need = self.squares[0] * self.squares[1] // 2  # markers sit on half of the squares
            size = self._dictionary_size()
            if size < need:
                raise ValueError(f"ChArUco board {self.squares[0]} x {self.squares[1]} needs {need} markers, "
                                 f"dictionary '{self.dictionary}' holds {size}")

    def _dictionary_size(self) -> int:
        return int(aruco_dictionary(self.dictionary).bytesList.shape[0])

    @property
    def symmetric(self) -> bool:
        """A checkerboard that looks the same turned by 180 degrees (both square counts odd, or both even)."""
        return self.kind == "checkerboard" and (self.squares[0] + self.squares[1]) % 2 == 0

    def turned_ids(self) -> np.ndarray:
        """(N,) id of each corner's place after turning the board by 180 degrees about its centre
        (corner i lands where corner N - 1 - i was)."""
        return np.arange(self.num_corners)[::-1].copy()

    def turn_transform(self) -> np.ndarray:
        """4x4 board -> board map of the 180-degree turn about the board's normal through its centre:
        a pose T of a turned detection is T @ turn_transform()."""
        cols, rows = self.inner
        t = np.diag([-1.0, -1.0, 1.0, 1.0])
        t[:2, 3] = [(cols - 1) * self.square, (rows - 1) * self.square]
        return t

    @property
    def inner(self) -> tuple[int, int]:
        """(columns, rows) of inner corners."""
        return self.squares[0] - 1, self.squares[1] - 1

    @property
    def num_corners(self) -> int:
        return self.inner[0] * self.inner[1]

    def object_points(self) -> np.ndarray:
        """(N, 3) inner corners in the board frame, m, in id order."""
        cols, rows = self.inner
        gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
        return np.stack([gx.ravel() * self.square, gy.ravel() * self.square, np.zeros(cols * rows)], axis=1)

    def _cv_charuco(self):
        import cv2

        return cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, aruco_dictionary(self.dictionary))

    def image(self, px_per_square: int, margin_squares: float = 0.5) -> tuple[np.ndarray, int]:
        """Grey (H, W) uint8 picture of the board with a white margin; returns (image, margin px).

        Square (i, j) covers pixels [margin + i s, margin + (i + 1) s); inner corner (c, r) lies at
        the pixel edge margin + (c + 1) s, margin + (r + 1) s.
        """
        s = int(px_per_square)
        m = int(round(margin_squares * s))
        cols, rows = self.squares
        if self.kind == "checkerboard":
            cells = (np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 1).astype(np.uint8) * 255
            body = np.kron(cells, np.ones((s, s), np.uint8))
        else:
            body = self._cv_charuco().generateImage((cols * s, rows * s), marginSize=0, borderBits=1)
        return np.pad(body, m, constant_values=255), m

    def _first_square_is_light(self, gray: np.ndarray, xy: np.ndarray) -> bool:
        """True when the outer square beyond corner 0 is lighter than the one beyond the last corner.

        Square (0, 0) is dark on our boards and square (columns - 1, rows - 1) is light (their
        parities differ), which tells the grid's two possible orderings apart."""
        cols, _ = self.inner

        def sample(corner: int, diagonal: int) -> float:
            p = xy[corner] + 0.5 * (xy[corner] - xy[diagonal])
            x, y = int(round(p[0])), int(round(p[1]))
            h, w = gray.shape[:2]
            x0, x1, y0, y1 = max(x - 1, 0), min(x + 2, w), max(y - 1, 0), min(y + 2, h)
            return float(gray[y0:y1, x0:x1].mean()) if x1 > x0 and y1 > y0 else 127.0

        last = len(xy) - 1
        return sample(0, cols + 1) > sample(last, last - cols - 1)

    def _find_checkerboard(self, gray: np.ndarray) -> np.ndarray | None:
        """(N, 2) inner corners in the detector's order, or None. The classic detector with
        sub-pixel refinement first (fast, ~0.05 px on sharp images), the sector-based one as fallback."""
        import cv2

        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_FAST_CHECK
        found, corners = cv2.findChessboardCorners(gray, self.inner, flags=flags)
        if found:
            side = np.linalg.norm(np.diff(corners.reshape(-1, 2), axis=0), axis=1).min()
            win = int(max(2, min(5, side / 3)))  # stay inside one square on small boards
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
            return cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), crit).reshape(-1, 2).astype(float)
        # Sector-based detector, plain: NORMALIZE_IMAGE and ACCURACY both miss small oblique boards
        # that the plain call finds; EXHAUSTIVE costs 2-3x the time for rare extra finds.
        found, corners = cv2.findChessboardCornersSB(gray, self.inner, flags=0)
        return corners.reshape(-1, 2).astype(float) if found else None

    def detect(self, gray: np.ndarray) -> BoardDetection | None:
        """Board corners in a grey image with sub-pixel refinement, or None when not found."""
        import cv2

        if self.kind == "checkerboard":
            xy = self._find_checkerboard(gray)
            if xy is None:
                return None
            cols, rows = self.inner
            v1, v2 = xy[1] - xy[0], xy[cols] - xy[0]
            if v1[0] * v2[1] - v1[1] * v2[0] < 0:
                # Rows listed bottom-up: a front view of the board has x then y turning clockwise
                # in the image (y down), like the printed board. Put the rows back in order.
                xy = xy.reshape(rows, cols, 2)[::-1].reshape(-1, 2).copy()
            if self.symmetric:
                if xy[0].sum() > xy[-1].sum():
                    xy = xy[::-1].copy()  # undecidable from one image: first corner towards the top-left
            elif self._first_square_is_light(gray, xy):
                xy = xy[::-1].copy()  # the grid was found from its far end: turn it by 180 degrees
            return BoardDetection(np.arange(self.num_corners), xy)
        detector = cv2.aruco.CharucoDetector(self._cv_charuco())
        ch_corners, ch_ids, _, _ = detector.detectBoard(gray)
        if ch_ids is None or len(ch_ids) < 6:
            return None
        return BoardDetection(ch_ids.ravel().astype(int), ch_corners.reshape(-1, 2).astype(float))
