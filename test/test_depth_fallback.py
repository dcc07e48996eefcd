"""Tests of core/depth_fallback: a 3D detector whose 2D sibling answers without usable depth.

The bundles are the shipped Pupil Invisible pair (gaze_3d, gaze_2d); the stream a simulated
walk whose depth is, in turn, the simulator's (it follows the gaze), missing (NaN), a
monocular mapper's near-constant distance (+-8 %) and the simulator's again. Each answer of
the fallback must be the used bundle's own (a plain ``OnlineDetector`` of it fed the same
samples, itself proven equal to the offline windows in test_detector.py), and the offline
``predict_recording`` with the fallback must give the same scores at each scene frame.
"""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.depth_fallback import (check_pair, DepthFallback,
                                                      load_fallback, usable_mask)
from gaze_object_detector.core.detection import Outcome
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.errors import BundleError, FeatureConfigError
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.scoring import predict_recording
from gaze_object_detector.resources import bundle_for, fallback_bundle_for, NO_FALLBACK
import numpy as np
import pytest


@pytest.fixture(scope='module')
def pair():
    return (load_bundle(bundle_for(1088, 1080, dims=3)),
            load_bundle(bundle_for(1088, 1080, dims=2)))


@pytest.fixture(scope='module')
def rec():
    """Simulate a 1.2 min walk: depth varying, missing, constant (+-8 %), varying again."""
    base = simulate_recording('fb', 's2', seed=11, minutes=1.2)
    xyz = base.gaze_xyz.copy()
    n = len(xyz)
    a, b, c = n // 4, n // 2, 3 * n // 4
    xyz[a:b, 2] = math.nan
    rng = np.random.default_rng(1)
    has = np.isfinite(xyz[b:c, 2])
    xyz[b:c, 2] = np.where(has, 0.6 * (1.0 + rng.uniform(-0.08, 0.08, c - b)), math.nan)
    return dataclasses.replace(base, gaze_xyz=xyz)


def _detectors(pair, enabled=True):
    three, two = (OnlineDetector(b) for b in pair)
    return three, two


def _run(detector, rec):
    out = {}
    for i, (t, (x, y, z)) in enumerate(zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist())):
        pushed = detector.push(t, x, y, z)
        if pushed.detection is not None:
            out[i] = pushed.detection
    return out


def test_online_fallback_answers_with_the_used_bundle(pair, rec):
    fallback = DepthFallback(*_detectors(pair))
    used = {}
    got = {}
    for i, (t, (x, y, z)) in enumerate(zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist())):
        pushed = fallback.push(t, x, y, z)
        used[i] = not fallback.using_fallback
        if pushed.detection is not None:
            got[i] = pushed.detection
    alone3 = _run(OnlineDetector(pair[0]), rec)
    alone2 = _run(OnlineDetector(pair[1]), rec)
    mask = usable_mask(rec.gaze_xyz)
    assert [used[i] for i in range(len(mask))] == mask.tolist()
    n = len(mask)
    # the stream's four parts: 3D, then 2D (no depth), 2D (constant), 3D again
    assert mask[n // 8: n // 4].all() and not mask[n // 4 + 200: 3 * n // 4].any()
    assert mask[-n // 8:].all()
    assert 0 < sum(1 for i in got if not mask[i]) == fallback.fallback_windows
    for i, det in got.items():
        alone = alone3 if mask[i] else alone2
        assert det == alone[i], i
    # every sample evaluated by the used bundle alone is answered (no NaN drop on 2D)
    assert set(got) == {i for i in alone2 if not mask[i]} | {i for i in alone3 if mask[i]}
    counts = fallback.counts
    assert counts.evaluations == len(got)
    assert counts.received == n and counts.no_depth == fallback.no_depth
    assert fallback.watch.switches == 3   # on at the start, off without depth, on at the end
    values = fallback.fallback_values()
    assert values['bundle in use'] == '3D'
    assert values['windows answered by the 2D fallback'] == str(fallback.fallback_windows)


def test_offline_predict_with_the_fallback_equals_online(pair, rec):
    pred = predict_recording(rec, pair[0], fallback=pair[1])
    fallback = DepthFallback(*_detectors(pair))
    online = {d.stamp_ns: d for d in _run(fallback, rec).values()}
    # each scene frame's window ends at its newest sample: the online answer there
    assert len(pred) > 100 and pred.fallback.any() and not pred.fallback.all()
    t = rec.gaze_t
    for t_end, score, fb in zip(pred.t_end.tolist(), pred.score.tolist(),
                                pred.fallback.tolist()):
        i = int(np.searchsorted(t, t_end, side='right')) - 1
        while not math.isfinite(rec.gaze_xyz[i, 2 if not fb else 0]):
            i -= 1   # the 3D window's newest sample has depth, the 2D one's a gaze point
        assert online[int(t[i])].score == pytest.approx(score, abs=1e-6)
    n = len(t)
    in_middle = (pred.t_end > t[n // 4 + 200]) & (pred.t_end < t[3 * n // 4])
    assert pred.fallback[in_middle].all()   # no depth, then constant depth: all 2D
    assert pred.fallback.sum() > in_middle.sum()   # and the first seconds (no depth yet)


def test_switching_restarts_the_flag_filter_and_enabled_follows(pair, rec):
    three, two = _detectors(pair)
    for d in (three, two):
        d.set_operating(-1.0, 0.0, 0.2)
    fallback = DepthFallback(three, two)
    assert fallback.using_fallback and not three.enabled and two.enabled
    fallback.enabled = False
    assert not two.enabled and not three.enabled
    fallback.enabled = True
    n = len(rec.gaze_t)
    for t, (x, y, z) in zip(rec.gaze_t[: n // 4].tolist(), rec.gaze_xyz[: n // 4].tolist()):
        fallback.push(t, x, y, z)
    assert not fallback.using_fallback and three.enabled and not two.enabled
    assert fallback.heatmap is three.heatmap and fallback.config is three.config
    fallback.configure(eval_rate_hz=10.0)
    assert three.eval_rate_hz == two.eval_rate_hz == 10.0
    with pytest.raises(FeatureConfigError):
        fallback.configure(eval_rate_hz=-1.0)


def test_a_sample_without_depth_while_3d_is_used_is_counted(pair, rec):
    fallback = DepthFallback(*_detectors(pair))
    n = len(rec.gaze_t)
    for t, (x, y, z) in zip(rec.gaze_t[: n // 4].tolist(), rec.gaze_xyz[: n // 4].tolist()):
        fallback.push(t, x, y, z)
    assert not fallback.using_fallback
    pushed = fallback.push(int(rec.gaze_t[n // 4]), 500.0, 500.0, math.nan)
    assert pushed.outcome is Outcome.NO_DEPTH and fallback.no_depth == 1
    assert fallback.counts.no_depth == 1


def test_pairs_and_files_are_checked(pair, tmp_path):
    three, two = pair
    with pytest.raises(FeatureConfigError, match='must be 3D'):
        DepthFallback(OnlineDetector(two), OnlineDetector(two))
    with pytest.raises(FeatureConfigError, match='same camera'):
        DepthFallback(OnlineDetector(three), OnlineDetector(two, width=1600, height=1200))
    with pytest.raises(BundleError, match='must be 2D'):
        check_pair(three, three, 'x.npz')
    neon2 = load_bundle(bundle_for(1600, 1200, dims=2))
    with pytest.raises(BundleError, match='1600x1200'):
        check_pair(three, neon2, 'neon_2d.npz')
    with pytest.raises(BundleError, match='fallback bundle'):
        load_fallback(three, tmp_path / 'missing.npz')
    assert load_fallback(two, bundle_for(1088, 1080, dims=2)) is None   # 2D needs none
    assert load_fallback(three, None) is None
    assert fallback_bundle_for('', 1088, 1080).name == 'gaze_2d.npz'
    assert fallback_bundle_for(NO_FALLBACK, 1088, 1080) is None
    assert fallback_bundle_for('a/b.npz', 1088, 1080) == tmp_path.__class__('a/b.npz')
    with pytest.raises(BundleError, match='fallback_model_path'):
        fallback_bundle_for('', 1920, 1080)
