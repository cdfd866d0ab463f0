"""Monotone cubic Hermite interpolation of keyframes: the Hermite curve itself, the
Fritsch-Carlson slope rule (the curve never leaves the range of the two keys it joins) and its
periodic form over a gait cycle."""

from __future__ import annotations

import numpy as np


def fc_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    """Fritsch-Carlson slope at a key between secants d0 (length h0) and d1 (length h1)."""
    if d0 * d1 <= 0:
        return 0.0
    w0, w1 = 2 * h1 + h0, h1 + 2 * h0
    return (w0 + w1) / (w0 / d0 + w1 / d1)


def hermite(xk: np.ndarray, yk: np.ndarray, mk: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Cubic Hermite through (xk, yk) with slopes mk, at x (clamped to [xk[0], xk[-1]])."""
    x = np.clip(np.asarray(x, dtype=float), xk[0], xk[-1])
    i = np.clip(np.searchsorted(xk, x, side="right") - 1, 0, len(xk) - 2)
    h = xk[i + 1] - xk[i]
    s = (x - xk[i]) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * yk[i] + h10 * h * mk[i] + h01 * yk[i + 1] + h11 * h * mk[i + 1]


def periodic_pchip(phases: np.ndarray, values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Periodic monotone cubic Hermite (period 1) through keys (K,), (K, ...) at ``phase`` (T,).

    One key gives a constant; between two keys the curve never leaves their range."""
    phases = np.asarray(phases, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(phases) == 1:
        return np.broadcast_to(values[0], (len(phase), *values.shape[1:])).copy()
    xk = np.concatenate([[phases[-1] - 1], phases, [phases[0] + 1]])
    yk = np.concatenate([values[-1:], values, values[:1]])
    out = np.empty((len(phase), *values.shape[1:]))
    flat_y = yk.reshape(len(xk), -1)
    flat_out = out.reshape(len(phase), -1)
    h = np.diff(xk)
    for c in range(flat_y.shape[1]):
        d = np.diff(flat_y[:, c]) / h
        m = np.zeros(len(xk))
        for k in range(1, len(xk) - 1):
            m[k] = fc_slope(h[k - 1], h[k], d[k - 1], d[k])
        m[0], m[-1] = m[-2], m[1]  # the wrapped keys repeat the last and first key
        # The curve over [phases[0], phases[0] + 1) covers one period; query in that window.
        p = phases[0] + np.mod(np.asarray(phase) - phases[0], 1.0)
        flat_out[:, c] = hermite(xk, flat_y[:, c], m, p)
    return out
