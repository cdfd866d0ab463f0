"""Numbers from the cells of a text table (CSV rows already split), with one-line errors."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from dataset_tools.errors import InputError


def number_cells(
    rows: Sequence[Sequence[str]],
    width: int,
    path: object,
    *,
    first_row: int,
    column_label: Callable[[int], str],
    skip: int = 0,
    allow_short: bool = False,
) -> np.ndarray:
    """(len(rows), width - skip) float array of the cells after the first ``skip`` of each row;
    an empty or 'nan' cell (and, with ``allow_short``, a missing trailing one) is NaN.
    ``first_row`` is the file's 1-based row number of rows[0]; ``column_label(i)`` names column
    i (counted from 0, ``skip`` included) in errors."""
    values = np.full((len(rows), width - skip), np.nan)
    for k, row in enumerate(rows):
        if len(row) > width or (len(row) < width and not allow_short):
            raise InputError(f"row {k + first_row} has {len(row)} cells, the header {width}", path)
        for i, cell in enumerate(row[skip:]):
            cell = cell.strip()
            if cell and cell.lower() != "nan":
                try:
                    values[k, i] = float(cell)
                except ValueError:
                    raise InputError(
                        f"row {k + first_row}, column {column_label(i + skip)}: '{cell}' is not a number", path
                    ) from None
    return values
