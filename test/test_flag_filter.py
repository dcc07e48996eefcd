"""The flag filter's smoothing and hysteresis.

Online equals offline, old bundles unchanged, the chooser's rule, bad values.
"""

from __future__ import annotations

import math

from gaze_object_detector.core.bundle import Bundle
from gaze_object_detector.core.detector import Detection, OnlineDetector
from gaze_object_detector.core.errors import BundleError
from gaze_object_detector.core.flag_filter import check_filter_spec, FlagFilter
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.operating import (debounce, filter_flags, FLIP_RATIO,
                                                     pick_filter)
from gaze_object_detector.learning.training import fit_bundle
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

MS = 1_000_000


@pytest.fixture(scope='module')
def small():
    """Return a small bundle (2D, G=6) trained here, and a recording it has not seen."""
    recs = [simulate_recording(f'f{k}', f's{k}', seed=60 + k, minutes=0.3) for k in range(2)]
    config = FeatureConfig(dims=2, grid=6, window=100, width=recs[0].width,
                           height=recs[0].height)
    return fit_bundle(recs, config, 'moments', 'moments'), \
        simulate_recording('g', 's9', seed=69, minutes=0.25)


def _feed(detector: OnlineDetector, rec) -> list[Detection]:
    out = []
    for t, (x, y, z) in zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist()):
        d = detector.push(t, x, y, z).detection
        if d is not None:
            out.append(d)
    return out


def test_smoothing_is_time_aware_and_hysteresis_holds_the_band() -> None:
    flt = FlagFilter(tau_s=1.0)
    flt.update(0, False, 0.0, 0.5)
    flt.update(1000 * MS, False, 1.0, 0.5)   # one tau later: 1 - 1/e of the way
    assert flt.smoothed == pytest.approx(1.0 - math.exp(-1.0))
    two = FlagFilter(tau_s=1.0)
    for t in (0, 500, 1000):                 # the same second in two steps, same score
        two.update(t * MS, False, 0.0 if t == 0 else 1.0, 0.5)
    assert two.smoothed == pytest.approx(flt.smoothed)
    band = FlagFilter(hysteresis=0.1)
    scores = [0.55, 0.61, 0.45, 0.41, 0.39, 0.55, 0.6, 0.61]
    out = [band.update(k * MS, s > 0.5, s, 0.5) for k, s in enumerate(scores)]
    assert out == [False, True, True, True, False, False, False, True]
    assert band.update(0, True, 0.58, 0.5) is False and band.smoothed == 0.58  # reset: low
    assert FlagFilter(hysteresis=0.1).update(0, True, math.nan, 0.5) is False


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 400), st.floats(0, 1)), max_size=80),
       st.sampled_from([0.0, 0.05, 0.2]), st.sampled_from([0.0, 0.1, 0.3]),
       st.sampled_from([0.0, 0.05, 0.5]), st.sampled_from([0.0, 0.05, 0.2]))
def test_offline_paths_equal_the_filter(steps, on, off, tau, hyst) -> None:
    """filter_flags (and its level + debounce split) give update()'s flags, step by step."""
    t = np.cumsum([s[0] * MS for s in steps], dtype=np.int64)
    score = np.array([s[1] for s in steps], dtype=np.float64)
    one = FlagFilter(on, off, tau, hyst)
    expected = [one.update(int(ti), bool(si > 0.4), float(si), 0.4)
                for ti, si in zip(t, score)]
    rec = np.zeros(len(t), dtype=object)
    got = filter_flags(rec, t, score, 0.4, FlagFilter(on, off, tau, hyst))
    assert got.tolist() == expected
    level = filter_flags(rec, t, score, 0.4, FlagFilter(0.0, 0.0, tau, hyst))
    assert filter_flags(rec, t, score, 0.4, FlagFilter(on, off), level).tolist() == expected
    assert debounce(t, level, on, off).tolist() == expected


@settings(max_examples=6, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from([0.0, 0.1]), st.sampled_from([0.0, 0.2]),
       st.sampled_from([0.1, 0.4]), st.sampled_from([0.0, 0.05]),
       st.sampled_from([0.0, 37.0]))
def test_online_equals_offline(small, on, off, tau, hyst, rate) -> None:
    """The node's OnlineDetector publishes what operating.filter_flags computes offline.

    At every sample or at an irregular 37 Hz (the EMA weighs the actual time steps).
    """
    bundle, rec = small
    raw = _feed(OnlineDetector(bundle, eval_rate_hz=rate), rec)
    stamps = np.array([d.stamp_ns for d in raw], dtype=np.int64)
    scores = np.array([d.score for d in raw])
    online = _feed(OnlineDetector(bundle, eval_rate_hz=rate, threshold=0.45,
                                  flag_filter=FlagFilter(on, off, tau, hyst)), rec)
    offline = filter_flags(np.zeros(len(raw)), stamps, scores, 0.45,
                           FlagFilter(on, off, tau, hyst))
    assert [d.detected for d in online] == offline.tolist()
    assert [d.score for d in online] == scores.tolist()


def test_old_bundle_filters_as_before(small) -> None:
    """A bundle whose flag_filter has only the durations filters the raw flag only."""
    bundle, rec = small
    old = Bundle(bundle.config, bundle.classifier_model, bundle.regressor_model,
                 {**bundle.metadata, 'threshold': 0.45,
                  'flag_filter': {'min_on_s': 0.2, 'min_off_s': 0.3}})
    assert old.flag_filter == {'min_on_s': 0.2, 'min_off_s': 0.3, 'tau_s': 0.0,
                               'hysteresis': 0.0}
    raw = _feed(OnlineDetector(old), rec)
    flags = np.array([d.detected for d in raw])
    online = OnlineDetector(old)
    online.set_operating(-1.0, 0.2, 0.3)   # the node's defaults: the bundle's
    assert online.flag_filter.to_dict() == old.flag_filter
    got = [d.detected for d in _feed(online, rec)]
    assert got == FlagFilter(0.2, 0.3).run([d.stamp_ns for d in raw], flags).tolist()
    assert (np.array(got) != flags).sum() > 0   # the filter did change decisions
    new = Bundle(bundle.config, bundle.classifier_model, bundle.regressor_model,
                 {**old.metadata, 'flag_filter': {**old.flag_filter, 'tau_s': 0.3}})
    smooth = OnlineDetector(new)
    smooth.set_operating(-1.0, 0.2, 0.3)   # keeps the bundle's tau_s
    assert smooth.flag_filter.tau_s == 0.3


def test_pick_filter_rule() -> None:
    """Best balanced accuracy within FLIP_RATIO x the truth's flips, else the nearest."""
    def cand(bal, flips, tau=0.0, hyst=0.0, on=0.0):
        return (bal, flips, {'min_on_s': on, 'min_off_s': 0.0, 'tau_s': tau,
                             'hysteresis': hyst})

    truth = 20.0
    cands = [cand(0.80, 60.0), cand(0.74, FLIP_RATIO * truth, tau=0.2),
             cand(0.72, 21.0, hyst=0.1), cand(0.74, 22.0, tau=0.5), cand(0.6, 10.0, on=1.0)]
    assert pick_filter(cands, truth) == cands[1]       # 0.74 within, the simpler of two
    assert pick_filter(cands[:1] + [cand(0.7, 50.0, on=0.5)], truth)[1] == 50.0  # nearest
    assert pick_filter(cands, math.nan) == cands[0]    # no truth rate: best accuracy


@pytest.mark.parametrize('kwargs, name', [
    ({'tau_s': -0.1}, 'tau_s'), ({'tau_s': math.nan}, 'tau_s'),
    ({'hysteresis': 1.5}, 'hysteresis'), ({'hysteresis': True}, 'hysteresis'),
    ({'min_off_s': math.inf}, 'min_off_s')])
def test_bad_settings_are_rejected_by_name(kwargs, name) -> None:
    with pytest.raises(ValueError, match=f'flag filter {name} must be'):
        FlagFilter(**kwargs)
    with pytest.raises(BundleError, match=f'flag_filter: {name} must be'):
        check_filter_spec(kwargs, 'b.npz')
    with pytest.raises(BundleError, match='flag_filter must be'):
        check_filter_spec([0.1], 'b.npz')
    with pytest.raises(ValueError, match='needs the scores'):
        FlagFilter(tau_s=0.1).run([0], [True])
