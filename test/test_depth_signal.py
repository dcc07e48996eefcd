"""Tests of core/depth_signal: the kind of a stream's depth, offline and per sample.

The streams are hand-made after the trackers' depth models (a monocular mapper's near-constant
distance with +-8 % noise, none at all) and the simulator's clean depth of both scenarios
(which follows the gaze).
"""

from __future__ import annotations

import math

from gaze_object_detector.core.depth_signal import (CONSTANT_SPREAD, depth_kind, depth_spread,
                                                    DepthWatch, MIN_DEPTH_SAMPLES,
                                                    SPREAD_OFF, SPREAD_ON)
from gaze_object_detector.data.simulate.simulation import simulate_recording
import numpy as np
import pytest


def _mapper(n: int, metres: float, seed: int = 0) -> np.ndarray:
    """Return a monocular mapper's depth: ``metres`` with +-8 % uniform noise."""
    return metres * (1.0 + np.random.default_rng(seed).uniform(-0.08, 0.08, n))


def _watch(z: np.ndarray) -> tuple[DepthWatch, list[bool]]:
    watch = DepthWatch()
    return watch, [watch.push(v) for v in z.tolist()]


@pytest.fixture(scope='module', params=['walk', 'tabletop'])
def scene_depth(request) -> np.ndarray:
    """Return the simulator's depth of the samples with a gaze point (1 min)."""
    rec = simulate_recording('d', 's1', seed=4, minutes=1.0, scenario=request.param)
    xyz = rec.gaze_xyz
    return xyz[np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1]), 2]


def test_kinds_offline(scene_depth):
    assert depth_kind(np.full(100, np.nan)) == 'none'
    assert depth_kind(np.array([0.0, -1.0, np.inf, np.nan])) == 'none'
    assert depth_kind([]) == 'none'
    for metres in (0.55, 2.0, 8.0):
        z = _mapper(5000, metres)
        assert depth_spread(z) == pytest.approx(0.16 / math.sqrt(12), abs=0.003)
        assert depth_kind(z) == 'constant'
    assert depth_kind(np.full(10, 1.5)) == 'constant'
    assert depth_kind(scene_depth) == 'varying'
    assert depth_spread(scene_depth) > 3 * CONSTANT_SPREAD


def test_spread_is_the_standard_deviation_of_log_depth():
    z = np.array([0.5, 1.0, 2.0, np.nan, -3.0, 4.0])
    assert depth_spread(z) == pytest.approx(float(np.std(np.log([0.5, 1.0, 2.0, 4.0]))),
                                            rel=1e-12)
    assert math.isnan(depth_spread([np.nan]))


def test_watch_never_uses_no_or_constant_depth():
    for z in (np.full(5000, np.nan), _mapper(20000, 0.6), _mapper(20000, 3.0, seed=1)):
        watch, usable = _watch(z)
        assert not any(usable)
        assert watch.switches == 0
    watch, _ = _watch(_mapper(20000, 0.6))
    assert watch.kind == 'constant' and 'constant depth' in watch.reason
    assert watch.spread == pytest.approx(0.046, abs=0.01)
    watch, _ = _watch(np.full(300, np.nan))
    assert watch.kind == 'none' and 'no depth' in watch.reason


def test_watch_uses_scene_depth_once_and_keeps_it(scene_depth):
    watch, usable = _watch(scene_depth)
    first = usable.index(True)
    assert first >= MIN_DEPTH_SAMPLES
    assert all(usable[first:])
    assert watch.switches == 1 and watch.kind == 'varying'
    assert watch.spread > SPREAD_ON


def test_watch_switches_off_when_depth_goes_and_back_when_it_returns(scene_depth):
    z = np.concatenate([scene_depth, np.full(1000, np.nan), scene_depth[:3000],
                        _mapper(8000, 1.0), scene_depth])
    watch, usable = _watch(z)
    n = len(scene_depth)
    assert usable[n - 1]
    off = usable.index(False, n)
    assert n < off < n + 200            # lost depth noticed within a window
    back = usable.index(True, off)
    assert n + 1000 + 400 < back < n + 1000 + 1000   # the 3D window refilled first
    const = usable.index(False, n + 4000)
    assert const < n + 4000 + 8000       # constant depth noticed within the mapper stretch
    assert usable[-1]
    assert watch.switches == 5


def test_watch_hysteresis_does_not_flap_at_the_threshold():
    # a stream whose spread sits between SPREAD_OFF and SPREAD_ON never switches
    rng = np.random.default_rng(3)
    mid = (SPREAD_OFF + SPREAD_ON) / 2
    z = np.exp(rng.normal(0.0, mid, 40000))
    watch, usable = _watch(z)
    assert watch.switches == 0 and not any(usable)
    watch = DepthWatch()
    for v in np.exp(rng.normal(0.0, 0.4, 5000)).tolist():
        watch.push(v)
    assert watch.usable
    for v in z.tolist():
        watch.push(v)
    assert watch.usable and watch.switches == 1
    watch.reset()
    assert not watch.usable and watch.switches == 0 and math.isnan(watch.spread)


def test_watch_ignores_bad_depth_values():
    watch = DepthWatch()
    for v in (math.nan, math.inf, -math.inf, 0.0, -2.0):
        assert watch.push(v) is False
    assert math.isnan(watch.spread) and watch.share == 0.0
