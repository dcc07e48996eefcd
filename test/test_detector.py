"""Tests of the pure online detector (no DDS): schedule, time checks, clamp, online = offline.

The model is the shipped bundle; the data a simulated recording. "Offline" is
``recording_windows`` (one window per scene frame) and ``Bundle.predict`` on all windows at once;
the online detector fed the same samples one by one must give the same answer at each
window's newest sample.
"""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detection import DetectorCounts, Outcome, Pushed
from gaze_object_detector.core.detector import Detection, OnlineDetector
from gaze_object_detector.core.errors import FeatureConfigError, GazeDetectorError
from gaze_object_detector.core.events import EventConfig
from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.heatmap import (cell_indices, FeatureConfig, featurize_arrays,
                                               SlidingHeatmap)
from gaze_object_detector.core.labels import cxcywh_to_boxes, recording_windows
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.training import fit_bundle
from gaze_object_detector.resources import default_bundle_path
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

NS = 1_000_000_000


@pytest.fixture(scope='module')
def bundle():
    return load_bundle(default_bundle_path(3))   # the shipped 3D bundle: depth matters


@pytest.fixture(scope='module')
def rec():
    return simulate_recording('online', 's3', seed=5, minutes=0.4)


@pytest.fixture(scope='module')
def events_bundle():
    """Train a small bundle on eye-movement events + moments (3D, T=100), trained here."""
    recs = [simulate_recording(f'ev{k}', f's{k}', seed=40 + k, minutes=0.5) for k in range(3)]
    config = FeatureConfig(dims=3, grid=10, window=100, events=EventConfig.for_camera(
        recs[0].width, recs[0].height))
    return fit_bundle(recs, config, 'events_moments', 'moments', label='frame')


@pytest.fixture(scope='module')
def cells_bundle():
    """Train a small bundle on the heatmap's cells (bagged trees + KNN, 2D, T=100)."""
    recs = [simulate_recording(f'c{k}', f's{k}', seed=60 + k, minutes=0.5) for k in range(2)]
    return fit_bundle(recs, FeatureConfig(dims=2, grid=10, window=100), 'tree', 'knn')


@pytest.fixture(params=['shipped', 'shipped_2d', 'events', 'cells'])
def any_bundle(request, bundle, events_bundle, cells_bundle):
    """Return a shipped bundle, or one of events + moments, or one on the cells.

    The shipped 3D and 2D bundles and the events one are moments forests (the window
    summary's path); the cells one takes the sparse cells' path.
    """
    return {'shipped': bundle, 'shipped_2d': load_bundle(default_bundle_path(2)),
            'events': events_bundle, 'cells': cells_bundle}[request.param]


def _feed(detector: OnlineDetector, t: np.ndarray, xyz: np.ndarray) -> list[Detection]:
    out = []
    for ti, (x, y, z) in zip(t.tolist(), xyz.tolist()):
        det = detector.push(ti, x, y, z).detection
        if det is not None:
            out.append(det)
    return out


def test_online_equals_offline_predict(any_bundle, rec):
    bundle = any_bundle
    windows = recording_windows(rec, bundle.config)
    score, detected, box = bundle.predict(windows.X)
    assert len(windows) > 100 and detected.any() and not detected.all()
    online = OnlineDetector(bundle)
    got = {d.stamp_ns: d for d in _feed(online, rec.gaze_t, rec.gaze_xyz)}
    n_valid = int((cell_indices(rec.gaze_xyz, bundle.config) >= 0).sum())
    assert online.counts.evaluations == n_valid - bundle.config.window + 1
    assert online.counts.invalid == len(rec.gaze_t) - n_valid and online.counts.resets == 0
    expect_box = cxcywh_to_boxes(box, rec.width, rec.height)
    for i, t_last in enumerate(windows.t_last.tolist()):
        det = got[t_last]
        assert det.window_start_ns == windows.t_first[i]
        assert det.samples == bundle.config.window
        assert det.detected == bool(detected[i])
        assert det.score == score[i] or (math.isnan(det.score) and math.isnan(score[i]))
        if det.detected:
            np.testing.assert_allclose(det.box, expect_box[i], rtol=0, atol=1e-9)
            cx, cy, w, h = det.center_size
            assert (cx - w / 2, cy + h / 2) == pytest.approx((det.box[0], det.box[3]))
        else:
            assert det.box is None and det.center_size is None
    assert online.counts.detections == sum(d.detected for d in got.values())


@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(100, 260), nan_share=st.floats(0, 0.3),
       min_fill=st.sampled_from([1.0, 0.5]))
def test_online_equals_offline_on_random_streams(any_bundle, seed, n, nan_share, min_fill):
    """Property: at every valid sample, online = offline on the same window (no resets).

    With events, the offline window of the first ``end + 1`` samples carries the event
    features of the whole stream up to there (the online history), cut to the window.
    """
    bundle = any_bundle
    cfg = bundle.config
    rng = np.random.default_rng(seed)
    t = 7 * NS + np.cumsum(rng.integers(0, 10_000_000, n)).astype(np.int64)  # ties too
    centre = rng.uniform([0, 0, 0.3], [cfg.width, cfg.height, 6.0])
    xyz = centre + rng.normal(0, 1, (n, 3)) * rng.uniform([5, 5, 0.05], [300, 300, 2])
    xyz[rng.random(n) < nan_share, rng.integers(0, 3)] = math.nan
    xyz[rng.random(n) < 0.05] *= 1.5   # some outside the image
    got = _feed(OnlineDetector(bundle, min_fill=min_fill), t, xyz)
    valid = cell_indices(xyz, cfg) >= 0
    first = int(math.ceil(min_fill * cfg.window))
    ends = np.flatnonzero(valid)[first - 1:]
    assert [d.stamp_ns for d in got] == t[ends].tolist()
    for det, end in zip(got, ends):   # the offline window of the first `end + 1` samples
        sel = slice(0, end + 1)
        part = cell_indices(xyz[sel], cfg) >= 0
        tail = np.flatnonzero(part)[-min(cfg.window, int(part.sum())):]
        X = featurize_arrays(t[sel][tail], xyz[sel][tail], t[end:end + 1],
                             dataclasses.replace(cfg, window=len(tail)))[0]
        if cfg.events is not None:   # event features see the whole history (velocities)
            X = featurize_arrays(t[sel], xyz[sel], t[end:end + 1],
                                 dataclasses.replace(cfg, window=len(tail)))[0]
        score, detected, box = bundle.predict(X)
        assert det.samples == len(tail) and det.detected == bool(detected[0])
        assert det.score == score[0] and det.window_start_ns == t[sel][tail][0]


def test_eval_rate_follows_sample_time(bundle, rec):
    online = OnlineDetector(bundle, eval_rate_hz=20.0)
    every = {d.stamp_ns: d for d in _feed(OnlineDetector(bundle), rec.gaze_t, rec.gaze_xyz)}
    dets = _feed(online, rec.gaze_t, rec.gaze_xyz)
    stamps = np.array([d.stamp_ns for d in dets])
    gaps = np.diff(stamps) / NS
    assert gaps.min() >= 0.05 and np.median(gaps) < 0.06 and len(dets) > 50
    for d in dets:   # the same window as when evaluating every sample
        assert d == every[d.stamp_ns]
    online.configure(eval_rate_hz=0.0)
    t = int(rec.gaze_t[-1])
    assert online.push(t + 1, 500.0, 500.0, 2.0).outcome is Outcome.EVALUATED
    assert online.push(t + 2, 500.0, 500.0, 2.0).detection is not None


def test_time_checks_resets_and_min_fill(bundle):
    cfg = bundle.config   # T = 100 samples = 0.5 s; resets beyond 0.5 s by default
    online = OnlineDetector(bundle, min_fill=0.5)
    t = 10 * NS + 5_000_000 * np.arange(60)
    xyz = np.tile([544.0, 540.0, 2.0], (60, 1))
    dets = _feed(online, t, xyz)
    assert len(dets) == 60 - cfg.window // 2 + 1 and dets[0].samples == cfg.window // 2
    # A late sample (older, within the gap) is dropped; time going far back resets.
    late = online.push(int(t[-1]) - 1_000_000, 544.0, 540.0, 2.0)
    assert late.outcome is Outcome.OUT_OF_ORDER and late.detection is None and not late.reset
    assert online.counts.out_of_order == 1 and online.counts.resets == 0
    back = online.push(int(t[0]) - 2 * NS, 544.0, 540.0, 2.0)
    assert back.reset and back.jump_ns == int(t[0]) - 2 * NS - int(t[-1])
    assert back.outcome is Outcome.KEPT and back.detection is None   # 1 sample < min_fill
    assert online.counts.resets == 1 and len(online.heatmap) == 1
    # A forward gap beyond reset_gap_s resets too; a larger reset_gap_s keeps the window.
    online.configure(reset_gap_s=5.0, min_fill=1.0)
    assert online.gap_ns == 5 * NS
    kept = online.push(int(t[0]), 544.0, 540.0, 2.0)
    assert kept.outcome is Outcome.KEPT and not kept.reset
    assert online.counts.resets == 1 and len(online.heatmap) == 2
    forward = online.push(int(t[0]) + 6 * NS, 544.0, 540.0, 2.0)
    assert forward.reset and forward.jump_ns == 6 * NS and forward.detection is None
    assert online.counts.resets == 2 and online.counts.received == 64


def test_invalid_clamped_and_disabled(bundle):
    online = OnlineDetector(bundle, min_fill=0.0)
    assert online.push(0, math.nan, 10.0, 1.0).outcome is Outcome.INVALID
    no_depth = online.push(1, 10.0, 10.0, math.nan)
    assert no_depth.outcome is Outcome.NO_DEPTH and no_depth.detection is None
    assert (online.counts.invalid, online.counts.no_depth) == (2, 1)
    pushed = online.push(2, -5.0, 2000.0, 1.0)   # outside the image: binned at the border
    assert pushed.outcome is Outcome.EVALUATED and not pushed.reset
    det = pushed.detection
    assert det is not None and det.samples == 1 and online.counts.clamped == 1
    online.enabled = False
    disabled = online.push(3, 10.0, 10.0, 1.0)
    assert disabled.outcome is Outcome.KEPT and len(online.heatmap) == 2
    assert online.counters()['evaluations'] == 1


def test_push_says_what_happened_and_the_counts_add_up(bundle):
    """Every kind of outcome, a reset with it or not; the counts are what push reported."""
    online = OnlineDetector(bundle, min_fill=0.0)   # 3D model; reset gap 0.5 s
    ms = 1_000_000
    stream = [(NS, 500.0, 500.0, 2.0),               # evaluated (min_fill 0)
              (NS + 5 * ms, math.nan, 500.0, 2.0),   # invalid
              (NS + 10 * ms, 500.0, 500.0, math.nan),   # no depth
              (NS + 2 * ms, 500.0, 500.0, 2.0),      # out of order (2 ms back)
              (3 * NS, 500.0, 500.0, math.nan),      # reset (2 s forward), no depth
              (4 * NS, 500.0, 500.0, 2.0),           # reset, evaluated
              (4 * NS + 5 * ms, 500.0, 500.0, 2.0)]  # evaluated
    got = [online.push(*sample) for sample in stream]
    assert [p.outcome for p in got] == [
        Outcome.EVALUATED, Outcome.INVALID, Outcome.NO_DEPTH, Outcome.OUT_OF_ORDER,
        Outcome.NO_DEPTH, Outcome.EVALUATED, Outcome.EVALUATED]
    assert [p.jump_ns for p in got] == [0, 0, 0, 0, 2 * NS - 10 * ms, NS, 0]
    assert [p.reset for p in got] == [False] * 4 + [True, True, False]
    assert all((p.detection is not None) == (p.outcome is Outcome.EVALUATED) for p in got)
    assert got[5].detection.samples == 1 and got[6].detection.samples == 2
    online.enabled = False
    assert online.push(4 * NS + 10 * ms, 500.0, 500.0, 2.0) == Pushed(Outcome.KEPT)
    counts = online.counters()
    assert list(counts) == [f.name for f in dataclasses.fields(DetectorCounts)]
    assert counts == {'received': 8, 'invalid': 3, 'no_depth': 2, 'out_of_order': 1,
                      'clamped': 0, 'resets': 2, 'evaluations': 3,
                      'detections': online.counts.detections,
                      'raw_detections': online.counts.raw_detections, 'bad_boxes': 0,
                      'missed': 0}


def test_box_clamp_to_image(bundle):
    online = OnlineDetector(bundle, width=1000, height=500)
    assert online.config.width == 1000 and online.config.height == 500
    assert online.clamp_box(0.5, 0.5, 0.2, 0.4) == pytest.approx((400.0, 150.0, 600.0, 350.0))
    # Partly outside: clamped; negative sizes taken by magnitude; fully outside: degenerate.
    assert online.clamp_box(0.95, 0.0, -0.2, 0.5) == pytest.approx((850.0, 0.0, 1000.0, 125.0))
    assert online.clamp_box(2.0, -1.0, 0.1, 0.1) == (1000.0, 0.0, 1000.0, 0.0)
    assert online.clamp_box(math.nan, 0.5, 0.1, 0.1) is None
    assert online.clamp_box(0.5, 0.5, math.inf, 0.1) is None


@pytest.mark.parametrize('binning', ['floor', 'round'])
def test_extreme_finite_values_bin_online_as_offline(bundle, binning):
    """1e308 (and friends) are clamped to the border cell online as offline, not dropped."""
    cfg = dataclasses.replace(bundle.config, binning=binning)
    values = [1e308, -1e308, 1.7976931348623157e308, -5e307, 3e-320, 0.0]
    xyz = np.array([(x, y, z) for x in values for y in (values[0], 500.0)
                    for z in (values[0], values[1], 2.0)])
    offline = cell_indices(xyz, cfg)
    heatmap = SlidingHeatmap(cfg)
    assert [heatmap.cell_of(*row) for row in xyz.tolist()] == offline.tolist()
    assert (offline >= 0).all()
    online = OnlineDetector(bundle, min_fill=0.0)
    dets = _feed(online, NS + 5_000_000 * np.arange(len(xyz)), xyz)
    assert online.counts.invalid == 0 and len(dets) == len(xyz)


def test_unusable_schedules_are_refused_with_the_rule(bundle):
    online = OnlineDetector(bundle)
    for kwargs, named in (({'eval_rate_hz': 1e-300}, 'eval_rate_hz=1e-300: use 0'),
                          ({'reset_gap_s': 0.001}, 'reset_gap_s=0.001: use 0'),
                          ({'expected_rate_hz': 1.0, 'reset_gap_s': 1.0}, r'\[5, 3600\]'),
                          ({'min_fill': math.nan}, 'finite')):
        with pytest.raises(FeatureConfigError, match=named):
            online.configure(**kwargs)
        with pytest.raises(FeatureConfigError, match=named):
            OnlineDetector(bundle, **kwargs)
    assert (online.eval_rate_hz, online.reset_gap_s, online.expected_rate_hz) == \
        (0.0, 0.0, 200.0)
    online.configure(eval_rate_hz=1e-3, reset_gap_s=0.025)   # the slowest, the shortest
    assert online.gap_ns == 25_000_000
    online.configure(expected_rate_hz=1.0, reset_gap_s=0.0)   # window 0.5 s < 5 periods
    assert online.gap_ns == 5 * NS


def test_gaps_in_the_sample_timeline_count_missed_samples(bundle):
    online = OnlineDetector(bundle)   # 200 Hz expected: 5 ms periods, resets beyond 0.5 s
    t = NS + 5_000_000 * np.array([0, 1, 2, 3, 13, 14, 16, 17, 18, 1000])
    _feed(online, t, np.tile([500.0, 500.0, 2.0], (len(t), 1)))
    # 3 -> 13 skips 9 samples, 14 -> 16 skips 1 (2 periods > 1.5); 18 -> 1000 is a reset.
    assert online.counts.missed == 10 and online.counts.resets == 1
    assert online.counters()['missed'] == 10


# ---------------------------------------------------------------- operating point (issue 13)


def test_threshold_sets_the_operating_point(bundle, rec):
    """``threshold`` t: detected = score > t at every evaluation; None: the bundle's rule."""
    plain = _feed(OnlineDetector(bundle), rec.gaze_t, rec.gaze_xyz)
    scores = np.array([d.score for d in plain])
    t = float(np.quantile(scores, 0.3))   # a threshold that changes many decisions
    assert ((scores > t) != np.array([d.detected for d in plain])).sum() > 10
    got = _feed(OnlineDetector(bundle, threshold=t), rec.gaze_t, rec.gaze_xyz)
    assert [d.stamp_ns for d in got] == [d.stamp_ns for d in plain]
    assert [d.score for d in got] == scores.tolist()   # the raw score is untouched
    assert [d.detected for d in got] == (scores > t).tolist()
    assert all((d.box is not None) == d.detected for d in got)
    # A no-op filter (0 s, 0 s) and threshold None equal the plain detector exactly.
    same = _feed(OnlineDetector(bundle, flag_filter=FlagFilter(0.0, 0.0)), rec.gaze_t,
                 rec.gaze_xyz)
    assert same == plain


def test_flag_filter_filters_the_published_flag_and_its_box(bundle, rec):
    """Published flag = FlagFilter over the raw flags; box iff published; raw score kept."""
    raw = _feed(OnlineDetector(bundle), rec.gaze_t, rec.gaze_xyz)
    raw_flags = np.array([d.detected for d in raw])
    stamps = np.array([d.stamp_ns for d in raw])
    expected = FlagFilter(0.2, 0.3).run(stamps, raw_flags)
    assert (expected != raw_flags).sum() > 10   # the filter changes decisions here
    online = OnlineDetector(bundle, flag_filter=FlagFilter(0.2, 0.3))
    got = _feed(online, rec.gaze_t, rec.gaze_xyz)
    assert [d.detected for d in got] == expected.tolist()
    assert [d.score for d in got] == [d.score for d in raw]
    assert online.counts.detections == expected.sum()
    assert online.counts.raw_detections == raw_flags.sum()
    assert online.counters()['raw_detections'] == raw_flags.sum()
    # The box of a published detection is the regressor's box of that window, also where
    # the raw flag is off (the filter holds the flag on).
    windows = recording_windows(rec, bundle.config)
    _, _, box = bundle.predict(windows.X)
    boxes = dict(zip(windows.t_last.tolist(), cxcywh_to_boxes(box, rec.width, rec.height)))
    held = 0
    for d, was in zip(got, raw_flags):
        assert (d.box is not None) == d.detected
        if d.detected and d.stamp_ns in boxes:
            np.testing.assert_allclose(d.box, boxes[d.stamp_ns], rtol=0, atol=1e-9)
            held += not was
    assert held > 0


def test_flag_filter_restarts_with_the_window(bundle):
    """After a time jump the window and the filter's history are both emptied."""
    cfg = bundle.config
    t = 10 * NS + 5_000_000 * np.arange(cfg.window)
    xyz = np.tile([544.0, 540.0, 2.0], (cfg.window, 1))

    def make(**kwargs: object) -> OnlineDetector:
        # threshold -1: the raw flag is always on; the filter publishes it after 10 s on.
        return OnlineDetector(bundle, threshold=-1.0, flag_filter=FlagFilter(10.0, 0.0),
                              **kwargs)

    online, kept = make(), make(reset_gap_s=120.0)
    for detector in (online, kept):
        dets = _feed(detector, t, xyz)
        assert len(dets) == 1 and not dets[0].detected and detector.counts.raw_detections == 1
    after = _feed(online, t + 60 * NS, xyz)   # a minute later: window and filter restart
    assert online.counts.resets == 1 and len(after) == 1 and not after[0].detected
    after = _feed(kept, t + 60 * NS, xyz)     # no reset: 60 s of raw "on" publish it
    assert kept.counts.resets == 0 and len(after) == cfg.window and all(d.detected for d in after)


def test_set_operating_and_checks():
    from gaze_object_detector.core.detector import (check_operating, check_resolution,
                                                    operating_threshold)
    from gaze_object_detector.core.errors import BundleError
    from gaze_object_detector.core.heatmap import FeatureConfig

    assert operating_threshold(-1.0) is None and operating_threshold(math.nan) is None
    assert operating_threshold(0.0) == 0.0 and operating_threshold(1) == 1.0
    for bad in (-0.5, 1.01, math.inf, -math.inf, 2.0):
        with pytest.raises(GazeDetectorError, match=r'threshold=.*\[0, 1\].*-1'):
            operating_threshold(bad)
    for name, bad in (('threshold', 'x'), ('threshold', True), ('min_on_s', -0.1),
                      ('min_off_s', math.nan), ('min_on_s', 1), ('min_off_s', 4000.0)):
        with pytest.raises(GazeDetectorError, match=name):
            check_operating(name, bad)
    check_operating('min_on_s', 0.25)
    check_operating('eval_rate_hz', -5.0)   # not an operating setting: not checked here
    cfg = FeatureConfig(dims=2, grid=4, window=10, width=1088, height=1080)
    assert check_resolution(cfg, 1088, 1080, False, 'b.npz') is None
    with pytest.raises(BundleError, match=r'b\.npz.*1088x1080.*1280x720.*allow'):
        check_resolution(cfg, 1280, 720, False, 'b.npz')
    warning = check_resolution(cfg, 1280, 720, True, 'b.npz')
    assert '1280x720' in warning and '1088x1080' in warning and 'b.npz' in warning


def test_set_operating_keeps_the_filter_state(bundle):
    online = OnlineDetector(bundle)
    assert online.flag_filter is None and online.threshold is None
    online.set_operating(0.4, 0.1, 0.2)
    assert online.threshold == 0.4 and online.flag_filter.to_dict() == {
        **bundle.flag_filter, 'min_on_s': 0.1, 'min_off_s': 0.2}   # the bundle's tau_s...
    flt = online.flag_filter
    flt.update(0, True, 0.9, 0.4)   # a score well above the threshold (the bundle may smooth)
    flt.update(NS, True, 0.9, 0.4)
    assert flt.state
    online.set_operating(math.nan, 0.5, 0.0)
    assert online.flag_filter is flt and flt.state and online.threshold is None
    assert flt.to_dict() == {**bundle.flag_filter, 'min_on_s': 0.5, 'min_off_s': 0.0}
    values = online.operating_values()
    assert values['flag filter min_on_s / min_off_s'] == '0.5 / 0'
    assert values['threshold'] == ("the model's rule" if bundle.threshold is None
                                   else f'{bundle.threshold:g}')
    with pytest.raises(GazeDetectorError):
        online.set_operating(3.0, 0.0, 0.0)
    assert online.threshold is None   # a refused setting changes nothing
