"""learning/selection: adapt's threshold rules and weight choice, against plain NumPy."""

import math

from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.core.sparse import Csr
from gaze_object_detector.learning import selection
import numpy as np
import pytest


def _windows(n, truth):
    t = np.arange(n, dtype=np.int64) * 33_000_000
    return LabelledWindows(_rows(n), label=truth.astype(np.int8),
                           box=np.zeros((n, 4)), t_first=t - 500_000_000, t_end=t, t_last=t,
                           recording=np.full(n, 'r'), subject=np.full(n, 's'),
                           frame_label=truth.astype(np.int8), scenario=np.full(n, 'x'))


def _rows(n):
    return Csr.from_arrays(np.arange(n + 1), np.zeros(n, np.int64), np.ones(n),
                           np.asarray([n, 4]))


def test_rules_pick_thresholds_as_documented():
    rng = np.random.default_rng(1)
    truth = rng.random(2000) < 0.3
    score = np.clip(0.2 + 0.4 * truth + rng.normal(0, 0.15, 2000), 0, 1)
    t = selection.rule_threshold('base rate', truth, score)
    assert (score > t).mean() == pytest.approx(truth.mean(), abs=0.01)
    best = selection.rule_threshold('balanced accuracy', truth, score)
    grid = np.linspace(0, 1, 501)
    assert selection.balanced(truth, score > best) >= max(
        selection.balanced(truth, score > g) for g in grid) - 1e-9
    platt = selection.rule_threshold('Platt', truth, score)
    assert 0.0 < platt < 1.0
    # Scores that rank backwards: no Platt threshold; one class: no threshold at all.
    assert selection.rule_threshold('Platt', truth, 1.0 - score) is None
    assert selection.rule_threshold('base rate', np.zeros(5, bool), score[:5]) is None


def test_later_blocks_choose_on_earlier_blocks_only():
    n = 900
    truth = (np.arange(n) // 50) % 2 == 0
    score = np.where(truth, 0.7, 0.3).astype(float)
    score[600:] -= 0.25        # the last block drifts: 0.45 object, 0.05 none
    win = _windows(n, truth)
    folds = [(np.setdiff1d(np.arange(n), b), b) for b in np.array_split(np.arange(n), 3)]
    values = selection.later_blocks(win, truth, score, folds, 'balanced accuracy')
    assert len(values) == 2 and values[0] == pytest.approx(1.0)
    # The threshold chosen on blocks 0-1 (0.5) is above the drifted object scores (0.45).
    assert values[1] == pytest.approx(0.5)
    rule, means = selection.best_rule(win, truth, score, folds)
    assert set(means) == set(selection.RULES) and not math.isnan(means[rule])


def test_choose_weight_takes_the_best_auc_on_the_rows_given():
    truth = np.r_[np.zeros(50, bool), np.ones(50, bool)]
    good, bad = truth + 0.1 * np.arange(100) / 100, 1.0 - truth.astype(float)
    assert selection.choose_weight(truth, {3: bad, 0: good}) == 0
    assert selection.choose_weight(truth, {3: good, 0: good}) == 3     # ties: the first
    assert selection.weight_name(0) == 'user only' and selection.weight_name(10) == '10'
