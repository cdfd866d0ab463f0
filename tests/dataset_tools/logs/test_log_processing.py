"""The processing steps on their own: exact on signals they must reproduce exactly."""

from __future__ import annotations

import numpy as np
import pytest
from log_fixtures import AXIS, SOLO8, quat_true

from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog
from dataset_tools.logs.mapping import apply_mapping, identity_mapping
from dataset_tools.logs.processing import (
    ProcessingConfig,
    Segment,
    continuous_quats,
    process,
    resample_linear,
    slerp,
    sort_dedupe,
    stale_runs,
    still_ends,
)


def test_linear_resampling_is_exact_on_linear_motion_with_jittered_stamps():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(1e6, 3e6, 2000))  # ns, irregular 330-1000 Hz
    slope = np.linspace(-2, 2, 8)
    values = 0.1 + t[:, None] * 1e-9 * slope
    grid = np.arange(t[0], t[-1], 2e7)
    out = resample_linear(t, values, grid)
    assert np.abs(out - (0.1 + grid[:, None] * 1e-9 * slope)).max() < 1e-12


def test_slerp_is_exact_on_constant_rate_rotation_and_ignores_sign_flips():
    t = np.arange(0, 3e9, 1e7)  # 100 Hz
    quat = quat_true(t * 1e-9)
    flipped = quat * np.where(np.arange(t.size) % 3 == 0, -1.0, 1.0)[:, None]
    grid = np.arange(-1e8, 3.2e9, 7e6)
    out, held = slerp(t, continuous_quats(flipped), grid)
    inside = (grid >= t[0]) & (grid <= t[-1])
    assert held == np.count_nonzero(~inside)
    assert np.abs(out[inside] - quat_true(grid[inside] * 1e-9)).max() < 1e-12
    assert np.allclose(out[grid < 0], quat[0]) and np.allclose(np.linalg.norm(out, axis=1), 1.0)
    assert np.allclose(np.cross(out[inside, :3], AXIS), 0.0, atol=1e-12)  # stays on the rotation axis


def test_sort_dedupe_keeps_the_first_sample_of_a_stamp():
    t = np.array([5, 1, 3, 3, 2, 5], dtype=np.int64)
    v = np.arange(6, dtype=float)[:, None]
    ts, (vs,), back, dup, conflicting = sort_dedupe(t, v)
    assert ts.tolist() == [1, 2, 3, 5] and vs[:, 0].tolist() == [1, 4, 2, 0]
    assert (back, dup, conflicting) == (2, 2, 2)


def test_stale_runs_and_still_ends():
    t = np.arange(100, dtype=np.int64) * 10_000_000  # 100 Hz
    q = np.arange(100, dtype=float)[:, None] * np.ones((1, 3))
    q[20:80] = q[20]  # 0.6 s frozen
    assert stale_runs(t, q, 0.5) == [(20, 79)]
    assert stale_runs(t, q, 0.7) == []
    r = np.r_[np.zeros(10), np.linspace(0, 1, 30), np.ones(10)][:, None]
    a, b = still_ends(r, 0.01)
    assert (a, b) == (10, 40)  # frames 11..38 move: one still frame kept next to them at each end


def _log(t_s, q, **kw):
    return JointLog("mem", "test", np.round(np.asarray(t_s) * 1e9).astype(np.int64), SOLO8, q, **kw)


def test_unwrap_undoes_encoder_wrap_and_is_recorded():
    t = np.arange(0, 2.0, 0.002)
    true = np.zeros((t.size, 8)) + np.linspace(2.5, 3.8, t.size)[:, None] * np.r_[1, np.zeros(7)]
    wrapped = (true + np.pi) % (2 * np.pi) - np.pi
    pieces, _ = process(_log(t, wrapped), ProcessingConfig(trim_still=False))
    steps = {s["step"]: s for s in pieces[0].steps}
    assert steps["unwrap"]["joints_changed"] == ["FL_HFE"]
    assert np.abs(pieces[0].q[:, 0] - np.interp(pieces[0].t_ns * 1e-9, t, true[:, 0])).max() < 1e-9


def test_gaps_split_short_pieces_dropped_and_segments_outside_the_log_refused():
    t = np.r_[np.arange(0, 2.0, 0.01), np.arange(2.3, 2.8, 0.01), np.arange(3.0, 5.0, 0.01)]
    q = np.tile(np.sin(t)[:, None], (1, 8))
    pieces, notes = process(_log(t, q), ProcessingConfig(trim_still=False))
    assert [p.time_range_s for p in pieces] == [(0.0, 1.98), (3.0, 4.98)]
    assert any("shorter than 1.0 s: dropped" in n for n in notes)
    with pytest.raises(InputError, match="segment 5.5:7.0 holds no data"):
        process(_log(t, q), ProcessingConfig(segments=(Segment(5.5, 7.0),)))
    pieces, notes = process(_log(t, q), ProcessingConfig(segments=(Segment(1.0, 4.0, "trot"),)))
    assert len(pieces) == 2 and all(p.skill == "trot" for p in pieces) and any("spans a gap" in n for n in notes)


def test_segment_parsing():
    assert Segment.parse("12.0:20.5=trot") == Segment(12.0, 20.5, "trot")
    assert Segment.parse("1:2") == Segment(1.0, 2.0, None)
    for bad in ("12-20=trot", "3:1=x", "a:b", "1:2=two words"):
        with pytest.raises(InputError):
            Segment.parse(bad)


def test_identity_mapping_in_degrees_and_bad_rates():
    log = _log([0.0, 0.1], np.full((2, 8), 90.0))
    mapped = apply_mapping(log, identity_mapping(SOLO8, "deg"))
    assert np.allclose(mapped.position, np.pi / 2)
    with pytest.raises(InputError, match="cut-off"):
        process(mapped, ProcessingConfig(lowpass_hz=30.0))
