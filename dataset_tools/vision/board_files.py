"""Board descriptions from anipose's files: a project's ``config.toml`` or a ``board.toml``.

Two spellings, both read from the ``[calibration]`` table, a ``[board]`` table or the top level:

- anipose's ``config.toml``: ``board_type`` ("checkerboard" or "charuco"), ``board_size =
  [x, y]``, ``board_square_side_length``, ``board_marker_length``, ``board_marker_bits``,
  ``board_marker_dict_number``;
- ``board.toml`` (aniposelib's board arguments): ``board_type``, ``board_x``, ``board_y``,
  ``square_length``, ``marker_length``, ``marker_bits``, ``dict_size``.

As in anipose, the size of a checkerboard counts its inner corners and that of a ChArUco board
its squares. Lengths are in the unit the user measured them in: anipose's documentation uses
millimetres, the default here (``unit``).
"""

from __future__ import annotations

from pathlib import Path

from dataset_tools.files import InputError, read_toml
from dataset_tools.vision.boards import Board

UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
PLAUSIBLE_SQUARE_M = (0.002, 0.5)  # printed boards: a few mm (microscopy) to half a metre


def _section(doc: dict) -> dict:
    for key in ("calibration", "board"):
        if isinstance(doc.get(key), dict) and any(str(k).startswith(("board_", "square")) for k in doc[key]):
            return doc[key]
    return doc


def _number(table: dict, keys: tuple[str, ...], path: Path, kind: type = float, required: bool = True):
    for key in keys:
        if key in table:
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or (kind is int and int(value) != value):
                raise InputError(f"'{key}' = {value!r}: expected {'an integer' if kind is int else 'a number'}", path)
            return kind(value)
    if required:
        raise InputError(f"no '{keys[0]}' in the board description", path)
    return None


def read_board_file(path: str | Path, unit: str = "mm") -> Board:
    """The Board an anipose ``config.toml`` or ``board.toml`` describes (InputError naming the file)."""
    path = Path(path)
    if unit not in UNITS:
        raise InputError(f"unknown board unit '{unit}' ({', '.join(UNITS)})")
    table = _section(read_toml(path, "board file"))
    kind = str(table.get("board_type", "charuco" if "marker_length" in table or "board_marker_length" in table
                         else "checkerboard")).lower()
    if kind not in ("checkerboard", "charuco"):
        raise InputError(f"board_type '{kind}': only checkerboard and charuco boards are supported", path)
    if "board_size" in table:
        size = table["board_size"]
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in size)):
            raise InputError(f"board_size = {size!r}: expected two integers [x, y]", path)
        nx, ny = size
    else:
        nx, ny = _number(table, ("board_x",), path, int), _number(table, ("board_y",), path, int)
    scale = UNITS[unit]
    square = _number(table, ("board_square_side_length", "square_length"), path) * scale
    lo, hi = PLAUSIBLE_SQUARE_M
    if not lo <= square <= hi:
        raise InputError(f"square side {square / scale:g} {unit} = {square:g} m is not a printable board "
                         f"({lo:g}-{hi:g} m); give --board-unit to say what unit the file uses", path)
    squares = (nx + 1, ny + 1) if kind == "checkerboard" else (nx, ny)
    marker, dictionary = 0.0, "4x4_50"
    if kind == "charuco":
        marker = _number(table, ("board_marker_length", "marker_length"), path) * scale
        bits = _number(table, ("board_marker_bits", "marker_bits"), path, int, required=False) or 4
        count = _number(table, ("board_marker_dict_number", "dict_size"), path, int, required=False) or 50
        dictionary = f"{bits}x{bits}_{count}"
    try:
        return Board(kind, squares, square, marker if kind == "charuco" else 0.03, dictionary)
    except ValueError as exc:
        raise InputError(str(exc), path) from None
