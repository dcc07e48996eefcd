"""Honest metrics (core.metrics), the flag filter and the operating point on training folds."""

from __future__ import annotations

import itertools
import math

from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.metrics import (best_threshold, binary_metrics,
                                               flips_per_minute, pooled_flips_per_minute,
                                               roc_auc)
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.operating import choose_operating, fold_metrics
import numpy as np
import pytest


def _pairwise_auc(y: np.ndarray, s: np.ndarray) -> float:
    pos, neg = s[y == 1], s[y == 0]
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_roc_auc_is_the_pairwise_probability_with_ties_one_half() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        y = rng.integers(0, 2, n)
        if y.min() == y.max():
            y[0] = 1 - y[0]
        s = rng.integers(0, 4, n).astype(float)  # many ties
        assert roc_auc(y, s) == pytest.approx(_pairwise_auc(y, s))
    assert roc_auc([0, 0, 1, 1], [0.1, 0.2, 0.3, 0.4]) == 1.0
    assert roc_auc([0, 0, 1, 1], [0.4, 0.3, 0.2, 0.1]) == 0.0
    assert roc_auc([0, 1, 0, 1], [0.5, 0.5, 0.5, 0.5]) == 0.5
    assert math.isnan(roc_auc([1, 1, 1], [0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match='0/1'):
        roc_auc([0, 2], [0.1, 0.2])


def test_binary_metrics_against_hand_counts() -> None:
    truth = [1, 1, 1, 0, 0, 0, 0, 0, 0, 0]
    detected = [1, 0, 0, 1, 0, 0, 0, 0, 0, 0]
    m = binary_metrics(truth, detected, np.linspace(0, 1, 10))
    assert m['accuracy'] == pytest.approx(0.7)
    assert m['majority'] == pytest.approx(0.7)  # always "no object" is as good here
    assert m['recall'] == pytest.approx(1 / 3)
    assert m['precision'] == pytest.approx(0.5)
    assert m['balanced_accuracy'] == pytest.approx((1 / 3 + 6 / 7) / 2)
    assert 0.0 <= m['roc_auc'] <= 1.0
    never = binary_metrics(truth, [0] * 10)
    assert math.isnan(never['precision']) and math.isnan(never['roc_auc'])
    assert never['balanced_accuracy'] == pytest.approx(0.5)


def test_flips_per_minute() -> None:
    t = np.arange(0, 61) * 1_000_000_000  # 60 s
    flag = (np.arange(61) // 10) % 2 == 1  # changes every 10 s: 6 times... minus the last
    assert flips_per_minute(t, flag) == pytest.approx(int((flag[1:] != flag[:-1]).sum()))
    assert math.isnan(flips_per_minute([0], [True]))
    pooled = pooled_flips_per_minute([(t, flag), (t, np.zeros(61, bool))])
    assert pooled == pytest.approx(flips_per_minute(t, flag) / 2)


def test_best_threshold_maximises_balanced_accuracy() -> None:
    rng = np.random.default_rng(1)
    y = rng.integers(0, 2, 200)
    s = np.clip(0.3 * y + rng.normal(0.3, 0.2, 200), 0, 1).round(2)
    t = best_threshold(y, s)
    got = binary_metrics(y, s > t)['balanced_accuracy']
    brute = max(binary_metrics(y, s > c)['balanced_accuracy'] for c in np.r_[-1, s])
    assert got == pytest.approx(brute)
    assert best_threshold([1, 1], [0.2, 0.9]) == 0.5  # one class: the default stays


def test_flag_filter_holds_changes_for_the_minimum_duration() -> None:
    ms = 1_000_000
    flt = FlagFilter(min_on_s=0.1, min_off_s=0.2)
    raw = [(0, True), (50, True), (100, True), (150, False), (200, True), (250, False),
           (300, False), (400, False), (450, False)]
    out = [flt.update(t * ms, d) for t, d in raw]
    # on once True has held 100 ms; a 50 ms drop is ignored; off after 200 ms of False.
    assert out == [False, False, True, True, True, True, True, True, False]
    assert flt.update(0, True) is False  # time went backwards: reset, must hold again
    passthrough = FlagFilter()
    flags = [True, False, True, True, False]
    assert passthrough.run(range(5), flags).tolist() == flags
    spec = FlagFilter.from_dict({'min_on_s': 0.5}).to_dict()
    assert spec == {'min_on_s': 0.5, 'min_off_s': 0.0, 'tau_s': 0.0, 'hysteresis': 0.0}
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match='min_on_s'):
            FlagFilter(min_on_s=bad)


def test_operating_point_and_fold_metrics_on_windows() -> None:
    recs = simulate_recordings(2, minutes=0.4, subjects=2, seed=4)
    config = FeatureConfig(dims=2, grid=5, window=100, width=recs[0].width,
                           height=recs[0].height)
    win = labelled_windows(recs, config)
    rng = np.random.default_rng(0)
    # A noisy score that follows the frame truth, delayed by nothing: flickers a lot.
    score = np.clip(0.35 * win.frame_label + rng.normal(0.35, 0.2, len(win)), 0, 1)
    op = choose_operating(win, score)
    assert set(op) == {'threshold', 'flag_filter', 'chosen_on'}
    raw = binary_metrics(win.frame_label, score > op['threshold'])['balanced_accuracy']
    assert op['chosen_on']['frame_balanced_accuracy'] >= raw - 0.02
    assert op['chosen_on']['flips_per_min'] <= pooled_flips_per_minute(
        [(win.t_end[win.recording == r], (score > op['threshold'])[win.recording == r])
         for r in np.unique(win.recording)])
    at = op['chosen_on']
    assert at['frame_at_threshold'] == binary_metrics(win.frame_label, score > op['threshold'],
                                                      score)
    assert at['at_threshold'] == binary_metrics(win.label, score > op['threshold'], score)
    # The frame label as the target: the threshold maximises the frame balanced accuracy.
    frame_op = choose_operating(win, score, label='frame')
    best = max(binary_metrics(win.frame_label, score > t)['balanced_accuracy']
               for t in np.unique(score))
    assert frame_op['chosen_on']['frame_at_threshold']['balanced_accuracy'] == \
        pytest.approx(best, abs=0.01)
    figures = fold_metrics(win, score, score > 0.5)
    assert len(figures) == 14 and 0.0 <= figures[3] <= 1.0 and figures[-1] > 0
    assert math.isnan(fold_metrics(win, score, score > 0.5, temporal=False)[-2])
