"""User files in and out, for both sides (dataset tools and trainer): one-line input errors, TOML
and CSV-cell reading, and atomic writes.

Input. ``InputError`` is unusable input: a corrupt, truncated or inconsistent file, or a bad
argument. Its message names the file (when there is one) and the problem on one line; both CLIs
print it and exit with code 2. ``read_toml`` and ``number_cells`` read the project's TOML inputs
(maps, calibrations, thresholds) and the cells of text tables with such errors.

Output. Bad input, an error or Ctrl-C must not leave half-written output: ``write_atomic`` writes
the content to a temporary name beside the target and ``os.replace`` moves it into place only once
it is complete. The temporary lies in the same folder so that the rename stays on one file system
(and so is atomic), and is removed when the writer fails. ``tempfile.mkstemp`` makes the temporary
readable by its owner only; it gets the mode a plain ``open`` would give (0o666 less the umask)
before the rename, so output stays readable as before.
"""

from __future__ import annotations

import os
import tempfile
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path


class InputError(Exception):
    """Input that cannot be used: a corrupt, truncated or inconsistent file, or a bad argument.

    The message names the file (when there is one) and the problem, on one line.
    """

    def __init__(self, problem: str, path: object | None = None):
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path is not None else problem)


def read_toml(path: str | Path, what: str) -> dict:
    """The parsed TOML document at ``path``. ``what`` names the kind of file in the errors:
    "<what> not found" or "not a readable <what> TOML (<reason>)", both naming the file."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} not found", path) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"not a readable {what} TOML ({exc})", path) from None


def number_cells(
    rows: Sequence[Sequence[str]],
    width: int,
    path: object,
    *,
    first_row: int,
    column_label: Callable[[int], str],
    skip: int = 0,
    allow_short: bool = False,
):
    """(len(rows), width - skip) float array of the cells after the first ``skip`` of each row
    (CSV rows already split); an empty or 'nan' cell (and, with ``allow_short``, a missing
    trailing one) is NaN. ``first_row`` is the file's 1-based row number of rows[0];
    ``column_label(i)`` names column i (counted from 0, ``skip`` included) in errors."""
    import numpy as np  # kept out of the module's imports: the CLIs' --help loads this module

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


def _umask() -> int:
    """The process umask, without changing it where Linux can tell (os.umask sets as it reads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, write: Callable[[Path], object], suffix: str = "") -> Path:
    """Call ``write(tmp)`` to write the file at a temporary path beside ``path``, then rename it onto
    ``path``. The temporary is ``.<name>.<random>.partial<suffix>``: give ``suffix`` (e.g. ".png")
    to writers that choose the format from the extension. On any exception (KeyboardInterrupt
    included) the temporary is removed, ``path`` is left as it was and the exception goes on. The
    parent folder must exist. Returns ``path``."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial" + suffix)
    tmp = Path(name)
    try:
        os.close(fd)
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see write_atomic)."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding=encoding))


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see write_atomic)."""
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))
