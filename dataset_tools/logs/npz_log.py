"""NPZ logs -> JointLog. Arrays: ``names`` (m,) str; ``position`` (or ``q``) (T, m); time as ``t_ns``
(T,) int ns or ``t`` (T,) s, or a scalar ``fps`` (or the ``fps`` argument); optional
``base_quat_xyzw`` (T, 4) at the same stamps; optional ``units`` ("rad" or "deg")."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog


def read_npz(path: str | Path, *, fps: float | None = None) -> JointLog:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"cannot read as an NPZ log ({exc})", path) from None
    if "names" not in arrays:
        raise InputError(f"NPZ log has no 'names' array (arrays: {', '.join(arrays) or 'none'})", path)
    pos = arrays.get("position", arrays.get("q"))
    if pos is None:
        raise InputError(f"NPZ log has no 'position' (or 'q') array (arrays: {', '.join(arrays)})", path)
    names = [str(n) for n in np.atleast_1d(arrays["names"])]
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != len(names):
        raise InputError(f"'position' has shape {pos.shape}, expected (T, {len(names)})", path)
    T = pos.shape[0]
    if T == 0:
        raise InputError("NPZ log has no samples", path)
    if "t_ns" in arrays:
        t_ns = np.asarray(arrays["t_ns"]).astype(np.int64)
        timing = {"time": "t_ns"}
    elif "t" in arrays:
        t = np.asarray(arrays["t"], dtype=np.float64)
        if not np.isfinite(t).all():
            raise InputError("'t' has non-finite values", path)
        t_ns = np.round(t * 1e9).astype(np.int64)
        timing = {"time": "t (s)"}
    else:
        rate = fps if fps is not None else (float(arrays["fps"]) if "fps" in arrays else None)
        if rate is None or not rate > 0:
            raise InputError("NPZ log has no 't_ns' or 't' array and no 'fps': give the sample rate with --fps", path)
        t_ns = np.round(np.arange(T) * (1e9 / rate)).astype(np.int64)
        timing = {"fps": float(rate)}
    if t_ns.shape != (T,):
        raise InputError(f"time array has shape {t_ns.shape}, expected ({T},)", path)
    units = str(arrays["units"]) if "units" in arrays else None
    if units not in (None, "rad", "deg"):
        raise InputError(f"'units' is {units!r}, expected 'rad' or 'deg'", path)
    log = JointLog(str(path), "npz", t_ns, names, pos, units=units, details={"samples": T, **timing})
    if "base_quat_xyzw" in arrays:
        quat = np.asarray(arrays["base_quat_xyzw"], dtype=np.float64)
        if quat.shape != (T, 4):
            raise InputError(f"'base_quat_xyzw' has shape {quat.shape}, expected ({T}, 4)", path)
        log.base_t_ns, log.base_quat_xyzw, log.base_source = t_ns.copy(), quat, "NPZ base_quat_xyzw"
    return log
