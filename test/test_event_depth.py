"""Robust depth columns (``EventConfig.depth_stats``): NumPy references, online = offline."""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.errors import FeatureConfigError
from gaze_object_detector.core.event_depth import BAND_LOG, ROBUST_NAMES, RobustDepth
from gaze_object_detector.core.event_windows import stream_events
from gaze_object_detector.core.events import event_names, EventConfig
from gaze_object_detector.core.heatmap import cell_indices, FeatureConfig, featurize_arrays
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.resources import share_path
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from test_events import _online   # the online feature rows of test_events

CFG = EventConfig.for_camera(1088, 1080)
ROBUST = dataclasses.replace(CFG, depth_stats='robust')
N_RAW = len(event_names(3))


def test_names_and_config():
    assert event_names(3, 'robust') == event_names(3) + list(ROBUST_NAMES)
    assert event_names(2, 'robust') == event_names(2)
    with pytest.raises(FeatureConfigError, match='depth_stats'):
        dataclasses.replace(CFG, depth_stats='median')
    raw = FeatureConfig(dims=3, events=CFG)
    assert 'depth_stats' not in raw.to_dict()['events']   # written as the first bundles
    robust = FeatureConfig(dims=3, events=ROBUST)
    assert FeatureConfig.from_dict(robust.to_dict()) == robust
    assert robust.n_events == raw.n_events + 4


def test_against_numpy_references():
    """Median, IQR, band share of ln z and the slope over time against NumPy's formulas.

    Tolerance: 1e-9 on the quantiles (the same order statistics, float rounding only);
    the slope within 1e-4 /s, as its sums quantise time to 1 us and ln z to 1e-6.
    """
    rng = np.random.default_rng(3)
    rd = RobustDepth()
    t = np.cumsum(rng.integers(4_000_000, 6_000_000, 100))
    zq = np.floor(np.exp(rng.normal(0.0, 0.5, 100) + 0.3 * np.arange(100) / 100) * 1000)
    for ti, z in zip(t.tolist(), zq.astype(int).tolist()):
        rd.push(ti, z)
    med, iqr, share, slope = rd.features()
    log_z = np.log(zq / 1000.0)
    assert med == pytest.approx(np.median(log_z), abs=1e-9)
    q25, q75 = np.quantile(log_z, [0.25, 0.75])
    assert iqr == pytest.approx(q75 - q25, abs=1e-9)
    assert share == np.mean(np.abs(log_z - np.median(log_z)) <= BAND_LOG)
    assert slope == pytest.approx(np.polyfit(t / 1e9, log_z, 1)[0], abs=1e-4)
    for _ in range(60):   # the oldest 60 out: the window's last 40
        rd.pop()
    med, iqr, _share, slope = rd.features()
    assert med == pytest.approx(np.median(log_z[60:]), abs=1e-9)
    assert slope == pytest.approx(np.polyfit(t[60:] / 1e9, log_z[60:], 1)[0], abs=1e-4)


def test_slope_of_a_ramp_and_a_constant_depth():
    rd = RobustDepth()
    for i in range(50):   # ln z rising by 0.5 /s, 200 Hz
        rd.push(i * 5_000_000, math.floor(math.exp(0.5 * i * 0.005) * 2000))
    assert rd.features()[3] == pytest.approx(0.5, abs=1e-3)
    flat = RobustDepth()
    for i in range(50):
        flat.push(i * 5_000_000, 1500)
    assert flat.features() == [math.log(1.5), 0.0, 1.0, 0.0]


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 300), nan_share=st.floats(0, 0.4),
       window=st.sampled_from([1, 7, 50]), window_s=st.sampled_from([None, 0.05, 0.3]))
def test_online_equals_offline_on_random_streams(seed, n, nan_share, window, window_s):
    """Property: ties, gaps, NaN, depth jumps and zeros; every window, every column."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.choice([0, 1, 4, 5, 8, 80], n) * 1_000_000).astype(np.int64)
    xy = 500 + np.cumsum(rng.normal(0, 3, (n, 2)), axis=0)
    xyz = np.c_[xy, rng.choice([0.0, 0.7, 1.2]) + rng.uniform(0, 12, n) * (rng.random(n) < 0.5)]
    xyz[rng.random(n) < nan_share, rng.integers(0, 3)] = math.nan
    valid = np.isfinite(xyz).all(axis=1)
    online = _online(ROBUST, t, xyz, valid, window, window_s, depth=True)
    t_valid = t[valid]
    end = np.arange(1, len(t_valid) + 1)
    start = (np.maximum(end - window, 0) if window_s is None else
             np.searchsorted(t_valid, t_valid - int(round(window_s * 1e9)), side='right'))
    offline = stream_events(t, xyz, valid, start, end, ROBUST, 3)
    assert np.array_equal(online, offline)
    raw = stream_events(t, xyz, valid, start, end, CFG, 3)   # the raw columns unchanged
    assert np.array_equal(offline[:, :N_RAW], raw)


def test_featurize_appends_the_robust_columns():
    rec = simulate_recording('ev', 's1', seed=11, minutes=0.3)
    config = FeatureConfig(dims=3, grid=10, window=100, events=ROBUST)
    X, _t_first, _t_end, t_last = featurize_arrays(rec.gaze_t, rec.gaze_xyz, rec.frame_t,
                                                   config)
    assert X.shape == (len(t_last), config.n_cells + N_RAW + 4)
    valid = cell_indices(rec.gaze_xyz, config) >= 0
    online = _online(ROBUST, rec.gaze_t, rec.gaze_xyz, valid, depth=True)
    rows = np.searchsorted(rec.gaze_t[valid], t_last, side='right') - 1
    dense = X.toarray()[:, config.n_cells:]
    assert np.array_equal(dense, online[rows].astype(np.float32))
    assert (dense[:, N_RAW + 1] > 0).any() and (dense[:, N_RAW + 2] < 1).any()


def test_shipped_3d_bundles_keep_the_raw_columns():
    for name in ('gaze_3d', 'neon_3d', 'pupil_core_3d'):
        cfg = load_bundle(share_path('models', f'{name}.npz')).config
        assert cfg.events is not None and cfg.events.depth_stats == 'raw'
        assert cfg.n_events == N_RAW
