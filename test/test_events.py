"""Eye-movement events: I-VT / I-DT on known streams, online window features = offline."""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.core.errors import FeatureConfigError
from gaze_object_detector.core.event_windows import label_stream, stream_events
from gaze_object_detector.core.events import (CAMERA_INTRINSICS, event_names, EventConfig,
                                              SlidingEvents)
from gaze_object_detector.core.heatmap import cell_indices, FeatureConfig, featurize_arrays
from gaze_object_detector.data.simulate.simulation import simulate_recording
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

NS = 1_000_000_000
CFG = EventConfig.for_camera(1088, 1080)
RAW = dataclasses.replace(CFG, smooth_samples=1)   # velocity from the previous sample
PX_PER_DEG = CFG.fx * math.pi / 180.0


def _online(config: EventConfig, t, xyz, valid, window=100, window_s=None,
            depth=False) -> np.ndarray:
    ev = SlidingEvents(config, window, window_s, depth)
    rows = []
    for ti, (x, y, z), ok in zip(np.asarray(t).tolist(), np.asarray(xyz).tolist(),
                                 np.asarray(valid).tolist()):
        if ok:
            ev.push(ti, x, y, z)
            rows.append(ev.features())
        else:
            ev.push_invalid()
    return np.array(rows).reshape(-1, ev.n_features)


def _windows(t_valid: np.ndarray, window: int, window_s: float | None = None):
    end = np.arange(1, len(t_valid) + 1)
    if window_s is None:
        return np.maximum(end - window, 0), end
    start = np.searchsorted(t_valid, t_valid - int(round(window_s * NS)), side='right')
    return start, end


def _named(row: np.ndarray, dims: int = 2) -> dict[str, float]:
    return dict(zip(event_names(dims), row.tolist()))


def test_fixation_saccade_and_pursuit_are_labelled_by_velocity():
    """0.5 s still, a 10 deg saccade in 30 ms, 0.5 s still, then 0.3 s pursuit at 15 deg/s."""
    t = np.arange(260) * 5_000_000
    x = np.full(260, 300.0)
    x[100:106] = 300 + np.linspace(1, 6, 6) / 6 * 10 * PX_PER_DEG
    x[106:] = 300 + 10 * PX_PER_DEG
    x[200:] += np.arange(60) * 0.005 * 40 * PX_PER_DEG   # 40 deg/s: pursuit (30..60)
    xy = np.c_[x, np.full(260, 500.0)]
    s = label_stream(t, xy, RAW)
    assert s['label'][0] == -1 and (s['label'][1:100] == 0).all()
    assert (s['label'][100:106] == 2).all() and (s['label'][106:200] == 0).all()
    assert (s['label'][201:] == 1).all()
    np.testing.assert_allclose(s['v'][101], 10 / 6 / 0.005, rtol=1e-9)
    f = _named(_online(RAW, t, np.c_[xy, np.full(260, np.nan)], np.ones(260, bool),
                       window=200)[199])
    assert f['sacc_count'] == 1 and f['sacc_amp_mean'] == pytest.approx(10.0, abs=1e-5)
    assert f['fix_count'] == 2 and f['fix_age'] == pytest.approx(93 * 0.005)
    assert f['fix_share'] == pytest.approx(193 / 200) and f['pursuit_share'] == 0
    assert f['v_peak'] == pytest.approx(10 / 6 / 0.005)
    assert f['dispersion'] == pytest.approx(10.0) and f['path'] == pytest.approx(10.0, 1e-5)
    assert f['idt_age'] > 0.4 and f['idt_count'] == 2
    last = _named(_online(RAW, t, np.c_[xy, np.full(260, np.nan)], np.ones(260, bool))[-1])
    assert last['fix_age'] == 0 and last['pursuit_share'] > 0.5
    assert last['slow_age'] == pytest.approx((259 - 106) * 0.005)


def test_hysteresis_keeps_a_saccade_until_it_slows_below_the_off_threshold():
    t = np.arange(8) * 5_000_000
    v = [0, 0, 120, 80, 70, 50, 20, 20]   # deg/s per step: on above 100, off below 60
    a = np.cumsum(np.array(v) * 0.005)
    s = label_stream(t, np.c_[300 + a * PX_PER_DEG, np.full(8, 500.0)], RAW)
    assert s['label'].tolist() == [-1, 0, 2, 2, 2, 1, 0, 0]


def test_no_velocity_across_a_gap_or_a_tie():
    t = np.array([0, 5, 5, 300, 305]) * 1_000_000   # a tie, then a 295 ms gap
    s = label_stream(t, np.c_[np.arange(5) * 1.0, np.zeros(5)], RAW)
    assert s['label'].tolist() == [-1, 0, -1, -1, 0]


def test_smoothing_keeps_tracker_noise_below_the_fixation_threshold():
    """0.3 deg of white noise per sample: raw velocity reads pursuit, smoothed fixation."""
    rng = np.random.default_rng(3)
    t = np.arange(400) * 5_000_000
    xy = 500 + rng.normal(0, 0.3 * PX_PER_DEG, (400, 2))
    raw, smooth = label_stream(t, xy, RAW), label_stream(t, xy, CFG)
    assert (raw['label'][1:] != 0).mean() > 0.5
    assert (smooth['label'][CFG.smooth_samples:] == 0).mean() > 0.95
    assert (smooth['label'][:CFG.smooth_samples] == -1).all()


def test_config_checks_and_round_trip():
    assert set(CAMERA_INTRINSICS) == {(1088, 1080), (1600, 1200), (1280, 720)}
    with pytest.raises(FeatureConfigError, match='1920x1080'):
        EventConfig.for_camera(1920, 1080)
    with pytest.raises(FeatureConfigError, match='saccade_off_deg_s'):
        dataclasses.replace(CFG, saccade_off_deg_s=20.0)
    with pytest.raises(FeatureConfigError, match='idt_min_samples'):
        dataclasses.replace(CFG, idt_min_samples=1)
    with pytest.raises(FeatureConfigError, match='fx'):
        dataclasses.replace(CFG, fx=math.nan)
    cfg = FeatureConfig(dims=3, events=CFG)
    assert FeatureConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.n_features == cfg.n_cells + 20 and 'events' in cfg.describe()
    old = FeatureConfig(dims=2).to_dict()   # a bundle written before events: no key
    assert 'events' not in old and FeatureConfig.from_dict(old).events is None
    with pytest.raises(FeatureConfigError, match='unknown'):
        FeatureConfig.from_dict({**cfg.to_dict(), 'events': {'fx': 1.0, 'typo': 2}})


@pytest.mark.parametrize('dims,window_s,events_window', [
    (3, None, 0), (2, None, 0), (2, 0.4, 0), (3, None, 300)])
def test_featurize_appends_the_online_features(dims, window_s, events_window):
    rec = simulate_recording('ev', 's1', seed=11, minutes=0.3)
    config = FeatureConfig(dims=dims, grid=10, window=100, window_s=window_s,
                           events=dataclasses.replace(CFG, window=events_window))
    X, _t_first, _t_end, t_last = featurize_arrays(rec.gaze_t, rec.gaze_xyz, rec.frame_t,
                                                   config)
    assert X.shape == (len(t_last), config.n_features)
    valid = cell_indices(rec.gaze_xyz, config) >= 0
    online = _online(config.events, rec.gaze_t, rec.gaze_xyz, valid, config.window, window_s,
                     dims == 3)
    t_valid = rec.gaze_t[valid]
    rows = np.searchsorted(t_valid, t_last, side='right') - 1
    dense = X.toarray()[:, config.n_cells:]
    assert np.array_equal(dense, online[rows].astype(np.float32))
    assert (dense[:, event_names(dims).index('invalid_share')] > 0).any()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 400), nan_share=st.floats(0, 0.4),
       window=st.sampled_from([1, 7, 50]), window_s=st.sampled_from([None, 0.05, 0.3]),
       dims=st.sampled_from([2, 3]))
def test_online_equals_offline_on_random_streams(seed, n, nan_share, window, window_s, dims):
    """Property: ties, gaps, saccades, NaN and depth jumps; every window, every feature."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.choice([0, 1, 4, 5, 8, 80], n) * 1_000_000).astype(np.int64)
    steps = rng.normal(0, 1, (n, 2)) * rng.choice([0.2, 3.0, 60.0], (n, 1))
    xyz = np.c_[500 + np.cumsum(steps, axis=0), rng.uniform(0.2, 12, n)]
    xyz[rng.random(n) < nan_share, rng.integers(0, 3)] = math.nan
    valid = np.isfinite(xyz[:, :dims]).all(axis=1)
    config = dataclasses.replace(CFG, idt_min_samples=int(rng.integers(2, 12)),
                                 idt_dispersion_deg=float(rng.uniform(0.2, 4)))
    online = _online(config, t, xyz, valid, window, window_s, dims == 3)
    start, end = _windows(t[valid], window, window_s)
    offline = stream_events(t, xyz, valid, start, end, config, dims)
    assert np.array_equal(online, offline)
