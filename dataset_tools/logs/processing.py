"""The processing chain from a mapped JointLog (robot joints, rad) to clip pieces.

Steps, in order, each recorded (a dict per step) in the provenance of the clips it made:
sort by stamp, drop duplicate stamps, detect stale runs (bit-identical readings), detect gaps
and split at those above ``max_gap_s``, unwrap angles, resample to ``fps`` (linear for joints,
slerp for the base quaternion), optional zero-phase low-pass (Butterworth, ``scipy.signal.
sosfiltfilt``), trim still stretches at the ends, cut ``segments`` (time ranges with a skill).
Times in segments and in the provenance are seconds from the log's first sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog
from dataset_tools.logs.processing_config import ProcessingConfig, Segment  # noqa: F401 (API)


@dataclass
class ClipPiece:
    """One clip's worth of processed data."""

    t_ns: np.ndarray  # (T,) int64 from 0 at the clip's first frame
    q: np.ndarray  # (T, n) rad, robot order
    base_quat_xyzw: np.ndarray  # (T, 4)
    time_range_s: tuple[float, float]  # first and last frame, seconds from the log's first sample
    skill: str | None
    steps: list[dict] = field(default_factory=list)


class _PieceFrames(NamedTuple):
    """One gap-free piece on the clip-rate grid, before the segments are cut."""

    grid_abs: np.ndarray  # (G,) float ns from the log's first sample
    q: np.ndarray  # (G, n) rad
    quat: np.ndarray  # (G, 4) x y z w
    steps: list[dict]  # the piece's own provenance steps


def _refuse_nonfinite(log: JointLog) -> None:
    bad = ~np.isfinite(log.position)
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        i = int(rows[0])
        cols = ", ".join(log.names[c] for c in np.flatnonzero(bad[i]))
        at = f"{(log.t_ns[i] - log.t_ns.min()) * 1e-9:.3f} s"
        raise InputError(
            f"joint values are not numbers (NaN/inf) in {rows.size} samples, the first at sample {i} ({at}; {cols}): "
            "fix or cut them out of the log",
            log.path,
        )


def sort_dedupe(t_ns: np.ndarray, *values: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], int, int, int]:
    """Sort by stamp (stable) and merge samples with the same stamp: each value is the first
    finite one among them (the first sample wins; messages that carry different joints at one
    stamp combine). Returns t, values, out-of-order count, duplicates merged, duplicates whose
    finite values differed from the kept ones."""
    back = int(np.count_nonzero(np.diff(t_ns) < 0))
    if back:
        order = np.argsort(t_ns, kind="stable")
        t_ns = t_ns[order]
        values = tuple(v[order] for v in values)
    same = np.diff(t_ns) == 0
    dup = int(np.count_nonzero(same))
    conflicting = 0
    if dup:
        starts = np.flatnonzero(np.r_[True, ~same])
        group = np.cumsum(np.r_[True, ~same]) - 1  # group index of every sample
        merged = []
        for v in values:
            if np.isfinite(v).all():
                kept = v[starts]
            else:
                n = v.shape[0]
                first = np.minimum.reduceat(np.where(np.isfinite(v), np.arange(n)[:, None], n), starts, axis=0)
                has = first < n
                kept = np.full((starts.size, v.shape[1]), np.nan)
                rows, cols = np.nonzero(has)
                kept[rows, cols] = v[first[rows, cols], cols]
            later = np.flatnonzero(np.r_[False, same])  # samples merged into an earlier one
            a, b = kept[group[later]], v[later]
            conflicting += int(np.count_nonzero(np.any(np.isfinite(a) & np.isfinite(b) & (a != b), axis=1)))
            merged.append(kept)
        t_ns = t_ns[starts]
        values = tuple(merged)
    return t_ns, list(values), back, dup, conflicting


def fill_partial(t_ns: np.ndarray, q: np.ndarray, names) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Joints missing from some samples (messages that carry a subset of the joints): samples
    before every joint has been seen and after one has been seen last are dropped (no
    extrapolation), the rest filled by linear interpolation over that joint's own samples.
    Returns t, q and the filled count per joint."""
    filled = {}
    bad = ~np.isfinite(q)
    if not bad.any():
        return t_ns, q, filled
    seen = ~bad
    if not seen.any(axis=0).all():
        missing = [names[j] for j in np.flatnonzero(~seen.any(axis=0))]
        raise InputError(f"joints {', '.join(missing)} have no value in any sample")
    a = int(np.max(np.argmax(seen, axis=0)))
    b = q.shape[0] - int(np.max(np.argmax(seen[::-1], axis=0)))
    q = q.copy()
    t = (t_ns - t_ns[0]).astype(np.float64)
    for j in np.flatnonzero(bad.any(axis=0)):
        ok = ~bad[:, j]
        q[bad[:, j], j] = np.interp(t[bad[:, j]], t[ok], q[ok, j])
        filled[names[j]] = int(bad[a:b, j].sum())
    return t_ns[a:b], q[a:b], filled


def stale_runs(t_ns: np.ndarray, q: np.ndarray, min_s: float) -> list[tuple[int, int]]:
    """(first, last) sample index of each run of bit-identical readings lasting >= min_s."""
    if q.shape[0] < 2:
        return []
    same = np.all(q[1:] == q[:-1], axis=1)
    edges = np.diff(np.r_[0, same.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # run of same[k]: samples k..end
    out = []
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        if t_ns[b] - t_ns[a] >= min_s * 1e9:
            out.append((a, b))
    return out


def resample_linear(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(G, n): values (T, n) at stamps t (T,) increasing, linearly interpolated at grid (G,) inside [t0, t_end]."""
    if t.size == 1:
        return np.repeat(values[:1], grid.size, axis=0)
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
    t0, t1 = t[i], t[i + 1]
    w = ((grid - t0) / (t1 - t0))[:, None]
    return values[i] + w * (values[i + 1] - values[i])


def continuous_quats(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions with signs chosen so that neighbours lie in the same hemisphere (the first with w >= 0)."""
    q = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    if q.shape[0] and q[0, 3] < 0:  # start in the w >= 0 hemisphere
        q = -q
    if q.shape[0] > 1:
        flip = np.cumsum(np.r_[False, np.sum(q[1:] * q[:-1], axis=1) < 0]) % 2 == 1
        q[flip] *= -1
    return q


def slerp(t: np.ndarray, quat: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, int]:
    """(G, 4) spherical linear interpolation of continuous unit quaternions (T, 4) at stamps t,
    holding the end values outside [t0, t_end]; also the number of grid points held."""
    held = int(np.count_nonzero((grid < t[0]) | (grid > t[-1])))
    if t.size == 1:
        return np.repeat(quat[:1], grid.size, axis=0), held
    g = np.clip(grid, t[0], t[-1])
    i = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 2)
    w = ((g - t[i]) / (t[i + 1] - t[i]))[:, None]
    q0, q1 = quat[i], quat[i + 1]
    dot = np.clip(np.sum(q0 * q1, axis=1, keepdims=True), -1.0, 1.0)
    theta = np.arccos(dot)
    s = np.sin(theta)
    small = s[:, 0] < 1e-9
    safe = np.where(small[:, None], 1.0, s)
    a = np.where(small[:, None], 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(small[:, None], w, np.sin(w * theta) / safe)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True), held


def lowpass(q: np.ndarray, fps: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass along time (scipy.signal.sosfiltfilt), q (T, n)."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(order, cutoff_hz, btype="low", fs=fps, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), q.shape[0] - 1)
    return sosfiltfilt(sos, q, axis=0, padlen=padlen)


def still_ends(q: np.ndarray, tol: float) -> tuple[int, int]:
    """[a, b) frames to keep: the still frames at each end (within ``tol`` of the end frame on
    every joint) are dropped, except the one next to the motion."""
    dev0 = np.max(np.abs(q - q[0]), axis=1) > tol
    dev1 = np.max(np.abs(q - q[-1]), axis=1) > tol
    if not dev0.any():
        return 0, 0
    a = max(int(np.argmax(dev0)) - 1, 0)
    b = min(q.shape[0] - int(np.argmax(dev1[::-1])) + 1, q.shape[0])
    return a, b


def _s(t_ns: int | float, t0: int) -> float:
    return round((float(t_ns) - t0) * 1e-9, 6)


def process(log: JointLog, cfg: ProcessingConfig | None = None) -> tuple[list[ClipPiece], list[str]]:
    """Clip pieces from a mapped log (robot joints, rad), and notes for the user.

    The stages run in the module docstring's order; each gives its provenance step(s), which
    every clip carries in that order (the log-wide ones first, then its piece's), and adds its
    notes for the user.
    """
    cfg = cfg or ProcessingConfig()
    _check_config(cfg)
    if log.num_samples == 0:
        raise InputError("log has no samples", log.path)
    notes: list[str] = []
    steps: list[dict] = []
    t, q, t0 = _clean(log, steps, notes)
    steps.append(_stale_step(t, q, t0, cfg.stale_s, notes))
    split, gaps = _gaps(t, t0, cfg.max_gap_s)
    steps.append(gaps)
    base, orientation = _base_orientation(log)
    steps.append(orientation)
    bounds = np.r_[0, split + 1, t.size]
    pieces = []
    for k in range(bounds.size - 1):
        a, b = int(bounds[k]), int(bounds[k + 1])
        piece = _process_piece(k, t[a:b], q[a:b], t0, base, log.names, cfg, notes)
        if piece is not None:
            pieces.append(piece)
    if cfg.segments:
        log_span = f"0-{_s(t[-1], t0):.3f} s{', with gaps' if split.size else ''}"
        out = _cut_segments(pieces, cfg.segments, steps, log_span, log.path, notes)
    else:
        out = [_piece(p.grid_abs, p.q, p.quat, None, steps + p.steps) for p in pieces]
    if not out:
        raise InputError("no clip left after processing: " + ("; ".join(notes) or "the log is empty"), log.path)
    return out, notes


def _check_config(cfg: ProcessingConfig) -> None:
    """Refuse a clip rate that is not positive and a low-pass cut-off outside (0, fps / 2)."""
    if not (np.isfinite(cfg.fps) and cfg.fps > 0):
        raise InputError(f"clip rate must be positive, got {cfg.fps}")
    if cfg.lowpass_hz is not None and not 0 < cfg.lowpass_hz < cfg.fps / 2:
        raise InputError(f"low-pass cut-off {cfg.lowpass_hz} Hz must lie in (0, {cfg.fps / 2}) Hz (half the clip rate)")


def _clean(log: JointLog, steps: list[dict], notes: list[str]) -> tuple[np.ndarray, np.ndarray, int]:
    """Sort by stamp, merge duplicate stamps and, when the messages carry different joint sets
    (NaN = not carried), fill the joints a message lacks. Returns t, q and t0, the first sorted
    stamp: the origin of every time in the provenance, kept even where filling drops the first
    samples."""
    partial = bool(log.details.get("names_vary"))
    if not partial:
        _refuse_nonfinite(log)
    t, (q,), back, dup, conflicting = sort_dedupe(log.t_ns, log.position)
    t0 = int(t[0])
    steps.append({"step": "sort", "by": "header stamp", "samples_out_of_order": back})
    steps.append(
        {
            "step": "dedupe",
            "rule": "same stamp: merged, the first finite value of each joint kept",
            "dropped": dup,
            "with_other_values": conflicting,
        }
    )
    if conflicting:
        notes.append(f"{conflicting} duplicate stamps carried other values than the kept sample")
    if partial:
        try:
            t, q, filled = fill_partial(t, q, log.names)
        except InputError as exc:
            raise InputError(exc.problem, log.path) from None
        steps.append(
            {"step": "partial_messages", "rule": "joints a message does not carry: linear in time", "filled": filled}
        )
    return t, q, t0


def _stale_step(t: np.ndarray, q: np.ndarray, t0: int, stale_s: float, notes: list[str]) -> dict:
    """Report the stale runs (a frozen sensor); they are kept in the clips, only named."""
    runs = stale_runs(t, q, stale_s)
    for a, b in runs:
        notes.append(f"stale readings (identical values) from {_s(t[a], t0):.3f} s to {_s(t[b], t0):.3f} s")
    return {
        "step": "stale",
        "rule": f"bit-identical readings for >= {stale_s} s",
        "runs_s": [[_s(t[a], t0), _s(t[b], t0)] for a, b in runs],
    }


def _gaps(t: np.ndarray, t0: int, max_gap_s: float) -> tuple[np.ndarray, dict]:
    """The sample indices after which the log splits (gaps above ``max_gap_s``), and the step
    that also counts the shorter gaps (over 1.5 source periods) the resampling bridges."""
    dt = np.diff(t)
    median_dt = float(np.median(dt)) if dt.size else 0.0
    split = np.flatnonzero(dt > max_gap_s * 1e9)
    bridged = int(np.count_nonzero((dt > 1.5 * median_dt) & (dt <= max_gap_s * 1e9))) if dt.size else 0
    step = {
        "step": "gaps",
        "max_gap_s": max_gap_s,
        "source_rate_hz": round(1e9 / median_dt, 3) if median_dt else None,
        "bridged_by_interpolation": bridged,
        "split_at_s": [[_s(t[i], t0), _s(t[i + 1], t0)] for i in split.tolist()],
    }
    return split, step


def _base_orientation(log: JointLog) -> tuple[tuple[np.ndarray, np.ndarray] | None, dict]:
    """The base orientation's sorted, deduped stamps and sign-continuous quaternions (None when
    the log has none: the clips hold the base level), and its step. Refuses non-unit quaternions."""
    if log.base_t_ns is None or not log.base_t_ns.size:
        return None, {
            "step": "base_orientation",
            "source": None,
            "assumption": "the log has no orientation source: base held level, identity quaternion",
        }
    bq = log.base_quat_xyzw
    bad = ~np.isfinite(bq).all(axis=1) | (np.linalg.norm(np.nan_to_num(bq), axis=1) < 0.5)
    if bad.any():
        raise InputError(
            f"base orientation ({log.base_source}) is not a unit quaternion at {int(bad.sum())} samples "
            f"(first: sample {int(np.flatnonzero(bad)[0])})",
            log.path,
        )
    bt, (bq,), _, bdup, _ = sort_dedupe(log.base_t_ns, bq)
    return (bt, continuous_quats(bq)), {
        "step": "base_orientation",
        "source": log.base_source,
        "samples": int(bt.size),
        "duplicates_dropped": bdup,
        "resample": "slerp, end values held outside its time range",
    }


def _process_piece(k, pt, pq, t0, base, names, cfg: ProcessingConfig, notes: list[str]) -> _PieceFrames | None:
    """Piece ``k`` (stamps pt, joints pq of one gap-free stretch) unwrapped, resampled to the
    clip rate, low-passed and trimmed as configured; None when it is too short or does not move."""
    psteps: list[dict] = [{"step": "piece", "index": k, "range_s": [_s(pt[0], t0), _s(pt[-1], t0)]}]
    if (pt[-1] - pt[0]) < cfg.min_clip_s * 1e9:
        notes.append(
            f"piece {k} ({_s(pt[0], t0):.3f}-{_s(pt[-1], t0):.3f} s) is shorter than {cfg.min_clip_s} s: dropped"
        )
        return None
    if cfg.unwrap:
        pq, step = _unwrap(pq, names)
        psteps.append(step)
    grid_abs, gq, gquat, step = _resample(k, pt, pq, t0, base, cfg.fps, notes)
    psteps.append(step)
    if cfg.lowpass_hz is not None:
        gq = lowpass(gq, cfg.fps, cfg.lowpass_hz, cfg.lowpass_order)
        psteps.append(
            {
                "step": "lowpass",
                "filter": "butterworth, zero-phase (scipy.signal.sosfiltfilt)",
                "cutoff_hz": cfg.lowpass_hz,
                "order": cfg.lowpass_order,
            }
        )
    if cfg.trim_still and not cfg.segments:  # segments choose their own ranges
        ka, kb = still_ends(gq, cfg.still_tol_rad)
        psteps.append(
            {
                "step": "trim_still",
                "tol_rad": cfg.still_tol_rad,
                "trimmed_start_s": round(ka / cfg.fps, 6),
                "trimmed_end_s": round((gq.shape[0] - kb) / cfg.fps, 6),
            }
        )
        if kb - ka < 2:
            notes.append(f"piece {k} does not move (all joints within {cfg.still_tol_rad} rad): dropped")
            return None
        gq, gquat, grid_abs = gq[ka:kb], gquat[ka:kb], grid_abs[ka:kb]
    return _PieceFrames(grid_abs, gq, gquat, psteps)


def _unwrap(pq: np.ndarray, names) -> tuple[np.ndarray, dict]:
    """Undo 2 pi encoder wrap-around on the joints that jump by more than pi (np.unwrap changes only those)."""
    wraps = np.any(np.abs(np.diff(pq, axis=0)) > np.pi, axis=0)
    changed = [names[j] for j in np.flatnonzero(wraps)]
    if changed:
        pq = pq.copy()
        pq[:, wraps] = np.unwrap(pq[:, wraps], axis=0)
    return pq, {"step": "unwrap", "period_rad": "2 pi", "joints_changed": changed}


def _resample(k, pt, pq, t0, base, fps: float, notes: list[str]):
    """Piece ``k`` on a grid at ``fps`` from its first stamp: joints linear, the base orientation
    by slerp (identity without one). Returns the grid (ns from the log's first sample), joints,
    quaternions and the step."""
    step_ns = 1e9 / fps
    rel = (pt - pt[0]).astype(np.float64)
    G = int(np.floor(rel[-1] / step_ns + 1e-9)) + 1
    grid_rel = np.round(np.arange(G) * step_ns)
    gq = resample_linear(rel, pq, grid_rel)
    grid_abs = grid_rel + float(pt[0] - t0)
    if base is not None:
        gquat, held = slerp((base[0] - t0).astype(np.float64), base[1], grid_abs)
        if held:
            notes.append(f"piece {k}: base orientation held at its end values for {held} frames outside its time range")
    else:
        gquat, held = np.tile([0.0, 0.0, 0.0, 1.0], (G, 1)), 0
    step = {"step": "resample", "fps": fps, "joints": "linear", "base": "slerp", "frames": G, "base_frames_held": held}
    return grid_abs, gq, gquat, step


def _cut_segments(
    pieces: list[_PieceFrames], segments, common: list[dict], log_span: str, path, notes: list[str]
) -> list[ClipPiece]:
    """One clip per segment and piece it overlaps (at least two frames; a segment across a gap
    gives several). Refuses a segment that holds no data."""
    out = []
    for seg in segments:
        found = 0
        for p in pieces:
            sel = (p.grid_abs >= seg.start_s * 1e9 - 0.5) & (p.grid_abs <= seg.end_s * 1e9 + 0.5)
            if np.count_nonzero(sel) < 2:
                continue
            found += 1
            sl = np.flatnonzero(sel)
            segment = {"step": "segment", "range_s": [seg.start_s, seg.end_s], "skill": seg.skill}
            out.append(_piece(p.grid_abs[sl], p.q[sl], p.quat[sl], seg.skill, common + p.steps + [segment]))
        if not found:
            raise InputError(f"segment {seg.start_s}:{seg.end_s} holds no data (the log spans {log_span})", path)
        if found > 1:
            notes.append(f"segment {seg.start_s}:{seg.end_s} spans a gap: {found} clips")
    return out


def _piece(grid_abs, q, quat, skill, steps) -> ClipPiece:
    t_ns = np.round(grid_abs - grid_abs[0]).astype(np.int64)
    rng = (round(grid_abs[0] * 1e-9, 6), round(grid_abs[-1] * 1e-9, 6))
    return ClipPiece(t_ns, np.ascontiguousarray(q), np.ascontiguousarray(quat), rng, skill, list(steps))
