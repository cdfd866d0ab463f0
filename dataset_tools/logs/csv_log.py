"""CSV logs -> JointLog: a header row of column names (joint names, and optionally a time column),
then one row per sample. Without a time column the sample rate must be given (``fps``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog

# Time columns recognised by name (case-insensitive): seconds, or nanoseconds for the *_ns names.
TIME_COLUMNS_S = ("time", "t", "timestamp", "stamp", "time_s", "t_s")
TIME_COLUMNS_NS = ("time_ns", "t_ns", "stamp_ns", "timestamp_ns")
QUAT_COLUMNS = ("qx", "qy", "qz", "qw")  # optional base orientation columns, x y z w


def time_stamps_ns(t: np.ndarray, in_ns: bool) -> np.ndarray:
    return t.astype(np.int64) if in_ns else np.round(t * 1e9).astype(np.int64)


def read_csv(path: str | Path, *, fps: float | None = None, time_column: str | None = None) -> JointLog:
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            sample = fh.read(4096)
            fh.seek(0)
            try:
                dialect = csv.Sniffer().sniff(sample, delimiters=",;\t ")
                delim = dialect.delimiter
            except csv.Error:
                delim = ","
            reader = csv.reader(fh, delimiter=delim)
            header = next(reader, None)
            rows = list(reader)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read as a CSV log ({exc})", path) from None
    if not header:
        raise InputError("empty CSV: no header row of column names", path)
    header = [h.strip() for h in header]
    lower = [h.lower() for h in header]
    if time_column is not None:
        if time_column not in header:
            raise InputError(f"no time column '{time_column}'; columns: {', '.join(header)}", path)
        tcol = header.index(time_column)
        in_ns = time_column.lower() in TIME_COLUMNS_NS or time_column.lower().endswith("_ns")
    else:
        tcol = next((i for i, h in enumerate(lower) if h in TIME_COLUMNS_S + TIME_COLUMNS_NS), None)
        in_ns = tcol is not None and lower[tcol] in TIME_COLUMNS_NS
    qcols = [lower.index(c) for c in QUAT_COLUMNS] if all(c in lower for c in QUAT_COLUMNS) else []
    jcols = [i for i in range(len(header)) if i != tcol and i not in qcols]
    if not jcols:
        raise InputError("no joint columns in the header", path)
    if not rows:
        raise InputError("CSV has a header but no samples", path)
    rows = [r for r in rows if any(v.strip() for v in r)]  # blank lines
    bad = next((i for i, r in enumerate(rows) if len(r) != len(header)), None)
    if bad is not None:
        raise InputError(f"row {bad + 1}: {len(rows[bad])} fields, the header has {len(header)}", path)
    try:
        data = np.array([[float(v) if v.strip() else np.nan for v in r] for r in rows], dtype=np.float64)
    except ValueError:
        bad = next(i for i, r in enumerate(rows) if not _floats(r))
        raise InputError(f"row {bad + 1}: a field is not a number: {','.join(rows[bad])[:80]}", path) from None
    if tcol is not None:
        t = data[:, tcol]
        if not np.isfinite(t).all():
            raise InputError(f"row {int(np.flatnonzero(~np.isfinite(t))[0]) + 1}: time is not a number", path)
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputError(
                f"time column '{header[tcol]}' goes backwards at row {i + 1} ({t[i - 1]} -> {t[i]}): "
                "rows must be in time order",
                path,
            )
        t_ns = time_stamps_ns(t, in_ns)
        timing = {"time_column": header[tcol], "time_unit": "ns" if in_ns else "s"}
    else:
        if fps is None:
            raise InputError(
                f"no time column ({', '.join(TIME_COLUMNS_S + TIME_COLUMNS_NS)}): give the sample rate with --fps", path
            )
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"--fps must be positive, got {fps}")
        t_ns = np.round(np.arange(len(rows)) * (1e9 / fps)).astype(np.int64)
        timing = {"time_column": None, "fps": float(fps)}
    log = JointLog(
        path=str(path),
        format="csv",
        t_ns=t_ns,
        names=[header[i] for i in jcols],
        position=data[:, jcols],
        details={"rows": len(rows), "delimiter": delim, **timing},
    )
    if qcols:
        log.base_t_ns = t_ns.copy()
        log.base_quat_xyzw = data[:, qcols]
        log.base_source = "CSV columns qx qy qz qw"
    return log


def _floats(row) -> bool:
    try:
        [float(v) for v in row if v.strip()]
        return True
    except ValueError:
        return False
