"""Scores, honest figures of a fold, and the operating point chosen on training folds.

A fitted classifier's score is the lean predict's: class-1 probability where the estimator
has ``predict_proba`` (k-NN, trees), else the logistic of ``decision_function`` (SVM), so
a threshold chosen here means the same to ``Bundle.predict``. :func:`fold_metrics` gives
every figure of :data:`~gaze_object_detector.core.metrics.METRICS` per window (the paper's
label) and per scene frame (the frame's own box flag, predicted by the window ending at
that frame), and flips per minute of the flag and of the frame truth. :func:`choose_operating`
picks the threshold and the :class:`~gaze_object_detector.core.flag_filter.FlagFilter`
durations from out-of-fold scores of the training set only. No ROS.
"""

from __future__ import annotations

import math
from typing import Any

from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.core.metrics import (best_threshold, binary_metrics, METRICS,
                                               pooled_flips_per_minute)
import numpy as np

#: The lean predict's rule without a stored threshold: detected = score > 0.5.
DEFAULT_THRESHOLD = 0.5

#: Figures of a classifier fold, in the order ``fold_scores(..., full=True)`` returns them.
CLASSIFIER_METRICS = (METRICS + tuple(f'frame_{m}' for m in METRICS)
                      + ('flips_per_min', 'truth_flips_per_min'))

#: Candidate minimum durations (s) of the flag filter.
FILTER_DURATIONS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)

#: Balanced accuracy the filter may give up for a flip rate nearer the ground truth's.
FILTER_TOLERANCE = 0.02


def classifier_scores(est: Any, X: Any) -> np.ndarray:
    """Class-1 score of a fitted scikit-learn classifier, in the lean predict's units."""
    if hasattr(est, 'predict_proba'):
        proba = np.asarray(est.predict_proba(X))
        classes = list(getattr(est, 'classes_', [0, 1]))
        return proba[:, classes.index(1)] if 1 in classes else np.zeros(len(proba))
    dec = np.asarray(est.decision_function(X), dtype=np.float64)
    return 1.0 / (1.0 + np.exp(-dec))


def _segments(win: LabelledWindows, values: np.ndarray) -> list[tuple[np.ndarray, Any]]:
    """Per recording, (t_end, values) in time order."""
    out = []
    for rid in np.unique(win.recording):
        rows = np.flatnonzero(win.recording == rid)
        rows = rows[np.argsort(win.t_end[rows], kind='stable')]
        out.append((win.t_end[rows], values[rows]))
    return out


def fold_metrics(win: LabelledWindows, score: np.ndarray, detected: np.ndarray,
                 temporal: bool = True) -> list[float]:
    """Every figure of :data:`CLASSIFIER_METRICS` for the test windows ``win``.

    ``temporal=False`` (random folds: the test frames are scattered in time) gives NaN
    flips per minute.
    """
    per_window = binary_metrics(win.label, detected, score)
    per_frame = binary_metrics(win.frame_label, detected, score)
    flips = truth = math.nan
    if temporal:
        flips = pooled_flips_per_minute(_segments(win, np.asarray(detected, bool)))
        truth = pooled_flips_per_minute(_segments(win, win.frame_label.astype(bool)))
    return ([per_window[m] for m in METRICS] + [per_frame[m] for m in METRICS]
            + [flips, truth])


def _filtered_balanced(win: LabelledWindows, detected: np.ndarray,
                       flt: FlagFilter) -> tuple[float, float]:
    flags = np.zeros(len(win), dtype=bool)
    for rid in np.unique(win.recording):
        rows = np.flatnonzero(win.recording == rid)
        rows = rows[np.argsort(win.t_end[rows], kind='stable')]
        flags[rows] = flt.run(win.t_end[rows], detected[rows])
    bal = binary_metrics(win.frame_label, flags)['balanced_accuracy']
    return bal, pooled_flips_per_minute(_segments(win, flags))


def choose_operating(win: LabelledWindows, score: np.ndarray,
                     label: str = 'window') -> dict[str, Any]:
    """Threshold and flag-filter durations from out-of-fold scores of training windows.

    The threshold maximises the balanced accuracy of ``score > threshold`` against the
    label the classifier learned (``win.target(label)``).
    The filter's ``min_on_s`` / ``min_off_s`` (:data:`FILTER_DURATIONS`) maximise the
    per-frame balanced accuracy of the filtered flag; among those within
    :data:`FILTER_TOLERANCE` (two points) of the best,
    the pair whose flips per minute come nearest the ground truth's wins, then the shortest.

    Returns:
        ``{'threshold': float, 'flag_filter': {'min_on_s', 'min_off_s'}, 'chosen_on': ...}``;
        ``chosen_on`` holds the figures of the choice, with every
        :data:`~gaze_object_detector.core.metrics.METRICS` figure of the unfiltered flag at
        the threshold per window (``at_threshold``) and per frame (``frame_at_threshold``).
    """
    threshold = best_threshold(win.target(label), score, DEFAULT_THRESHOLD)
    detected = score > threshold
    truth_flips = pooled_flips_per_minute(_segments(win, win.frame_label.astype(bool)))
    trials = []
    for on in FILTER_DURATIONS:
        for off in FILTER_DURATIONS:
            bal, flips = _filtered_balanced(win, detected, FlagFilter(on, off))
            trials.append((bal, flips, on, off))
    best = max(t[0] for t in trials if not math.isnan(t[0])) if trials else math.nan
    near = [t for t in trials
            if not math.isnan(t[0]) and t[0] >= best - FILTER_TOLERANCE] or trials
    gap = (lambda t: abs(t[1] - truth_flips)) if not math.isnan(truth_flips) else \
        (lambda t: 0.0)
    bal, flips, on, off = min(near, key=lambda t: (gap(t), t[2] + t[3]))
    return {'threshold': float(threshold),
            'flag_filter': {'min_on_s': float(on), 'min_off_s': float(off)},
            'chosen_on': {'windows': int(len(win)), 'frame_balanced_accuracy': float(bal),
                          'flips_per_min': float(flips),
                          'truth_flips_per_min': float(truth_flips),
                          # The unfiltered flag at the threshold, on the same scores.
                          'at_threshold': binary_metrics(win.label, detected, score),
                          'frame_at_threshold': binary_metrics(win.frame_label, detected,
                                                               score)}}
