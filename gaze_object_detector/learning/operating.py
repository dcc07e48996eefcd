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

from gaze_object_detector.core.flag_filter import DEFAULT_THRESHOLD, FlagFilter
from gaze_object_detector.core.labels import LabelledWindows
from gaze_object_detector.core.metrics import (best_threshold, binary_metrics, METRICS,
                                               pooled_flips_per_minute)
import numpy as np

#: Figures of a classifier fold, in the order ``fold_scores(..., full=True)`` returns them.
CLASSIFIER_METRICS = (METRICS + tuple(f'frame_{m}' for m in METRICS)
                      + ('flips_per_min', 'truth_flips_per_min'))

#: Candidate minimum durations (s) of the flag filter (``min_on_s``, ``min_off_s``).
FILTER_DURATIONS = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0)

#: Candidate time constants (s) of the filter's score average (``tau_s``).
FILTER_TAUS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)

#: Candidate half-widths of the filter's hysteresis band (``hysteresis``, score units).
FILTER_HYSTERESIS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2)

#: The chosen filter's flips per minute may be at most this many times the ground truth's
#: (on the training windows' out-of-fold scores). Below the 1.5 the detector aims at: the
#: node evaluates every sample (the training windows every ``--stride``-th) and on
#: recordings the choice has not seen.
FLIP_RATIO = 1.25


def classifier_scores(est: Any, X: Any) -> np.ndarray:
    """Class-1 score of a fitted scikit-learn classifier, in the lean predict's units."""
    if hasattr(est, 'predict_proba'):
        proba = np.asarray(est.predict_proba(X))
        classes = list(getattr(est, 'classes_', [0, 1]))
        return proba[:, classes.index(1)] if 1 in classes else np.zeros(len(proba))
    dec = np.asarray(est.decision_function(X), dtype=np.float64)
    return 1.0 / (1.0 + np.exp(-dec))


def recording_flips(recording: np.ndarray, t_end: np.ndarray, values: np.ndarray) -> float:
    """Flips per minute of ``values``, each recording in time order, pooled."""
    segments = []
    for rid in np.unique(recording):
        rows = np.flatnonzero(recording == rid)
        rows = rows[np.argsort(t_end[rows], kind='stable')]
        segments.append((t_end[rows], values[rows]))
    return pooled_flips_per_minute(segments)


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
        flips = recording_flips(win.recording, win.t_end, np.asarray(detected, bool))
        truth = recording_flips(win.recording, win.t_end, win.frame_label.astype(bool))
    return ([per_window[m] for m in METRICS] + [per_frame[m] for m in METRICS]
            + [flips, truth])


def _frame_balanced(truth: np.ndarray, flags: np.ndarray) -> float:
    """Balanced accuracy of ``flags`` against ``truth`` (NaN when a class is absent)."""
    pos, neg = truth.sum(), (~truth).sum()
    if pos == 0 or neg == 0:
        return math.nan
    return float(0.5 * ((flags & truth).sum() / pos + (~flags & ~truth).sum() / neg))


def filter_flags(recording: np.ndarray, t_ns: np.ndarray, score: np.ndarray,
                 threshold: float, flt: FlagFilter,
                 level: np.ndarray | None = None) -> np.ndarray:
    """Return the filtered flag of every window, each recording in time order, fresh filter.

    What the node publishes for these scores (``OnlineDetector``: the same class, the same
    ``score > threshold``). ``recording`` and ``t_ns`` (e.g. a
    :class:`~gaze_object_detector.core.labels.LabelledWindows`' ``recording`` and
    ``t_end``) order the windows. ``level``, if given, replaces the raw flag and the
    score: the flags of stages 1-2 (a filter with only ``tau_s`` / ``hysteresis``), to
    which ``flt`` (durations only) adds the debounce: the same result as one filter with
    all four.
    """
    flags = np.zeros(len(t_ns), dtype=bool)
    for rid in np.unique(recording):
        rows = np.flatnonzero(recording == rid)
        rows = rows[np.argsort(t_ns[rows], kind='stable')]
        t = t_ns[rows].tolist()
        if level is not None:
            flags[rows] = flt.run(t, level[rows].tolist())
        else:
            s = score[rows]
            flags[rows] = flt.run(t, (s > threshold).tolist(), s.tolist(), threshold)
    return flags


def debounce(t_ns: np.ndarray, level: np.ndarray, min_on_s: float,
             min_off_s: float) -> np.ndarray:
    """``FlagFilter(min_on_s, min_off_s).run(t_ns, level)`` of one time-ordered recording.

    The same flags (``test/test_flag_filter.py`` checks it), computed per run of equal
    ``level`` rather than per window, so trying many durations stays fast.
    """
    flt = FlagFilter(min_on_s, min_off_s)
    t = np.asarray(t_ns, dtype=np.int64)
    level = np.asarray(level, dtype=bool)
    out = np.zeros(len(level), dtype=bool)
    if not len(level):
        return out
    starts = np.concatenate(([0], np.flatnonzero(level[1:] != level[:-1]) + 1))
    ends = np.append(starts[1:], len(level))
    state = False
    for s, e, v in zip(starts.tolist(), ends.tolist(), level[starts].tolist()):
        out[s:e] = state
        if v != state:
            need = flt.min_off_ns if state else flt.min_on_ns
            j = s + int(np.searchsorted(t[s:e], t[s] + need, side='left'))
            if j < e:
                out[j:e] = state = v
    return out


def _candidates(win: LabelledWindows, score: np.ndarray, threshold: float,
                truth: np.ndarray) -> list[tuple[float, float, dict[str, float]]]:
    """(frame balanced accuracy, flips per minute, settings) of every candidate filter."""
    segments = []
    for rid in np.unique(win.recording):
        rows = np.flatnonzero(win.recording == rid)
        segments.append(rows[np.argsort(win.t_end[rows], kind='stable')])
    minutes = sum((int(win.t_end[r[-1]]) - int(win.t_end[r[0]])) / 60e9
                  for r in segments if len(r) > 1)
    out = []
    for tau in FILTER_TAUS:
        for hyst in FILTER_HYSTERESIS:
            level = filter_flags(win.recording, win.t_end, score, threshold,
                                 FlagFilter(0.0, 0.0, tau, hyst))
            for on in FILTER_DURATIONS:
                for off in FILTER_DURATIONS:
                    flags = np.zeros(len(win), dtype=bool)
                    flips = 0
                    for rows in segments:
                        f = debounce(win.t_end[rows], level[rows], on, off)
                        flags[rows] = f
                        flips += int((f[1:] != f[:-1]).sum())
                    out.append((_frame_balanced(truth, flags),
                                flips / minutes if minutes > 0 else math.nan,
                                {'min_on_s': on, 'min_off_s': off, 'tau_s': tau,
                                 'hysteresis': hyst}))
    return out


def pick_filter(candidates: list[tuple[float, float, dict[str, float]]],
                truth_flips: float) -> tuple[float, float, dict[str, float]]:
    """Apply the rule of :func:`choose_operating` to (balanced accuracy, flips, settings).

    Among candidates whose flips per minute are at most :data:`FLIP_RATIO` x
    ``truth_flips``, the best balanced accuracy; if none is (or the truth's rate is
    unknown), the one whose flips come nearest ``truth_flips``. Ties: the simplest (the
    smallest ``tau_s``, then ``hysteresis``, then ``min_on_s + min_off_s``).
    """
    def simple(c: tuple[float, float, dict[str, float]]) -> tuple[float, float, float]:
        f = c[2]
        return (f['tau_s'], f['hysteresis'], f['min_on_s'] + f['min_off_s'])

    valid = [c for c in candidates if not math.isnan(c[0])] or candidates
    if math.isnan(truth_flips):
        return max(valid, key=lambda c: (c[0], tuple(-v for v in simple(c))))
    within = [c for c in valid if c[1] <= FLIP_RATIO * truth_flips]
    if within:
        return max(within, key=lambda c: (c[0], tuple(-v for v in simple(c))))
    return min(valid, key=lambda c: (abs(c[1] - truth_flips), simple(c)))


def choose_operating(win: LabelledWindows, score: np.ndarray, label: str = 'window',
                     threshold: float | None = None) -> dict[str, Any]:
    """Threshold and flag filter from out-of-fold scores of training windows.

    The threshold maximises the balanced accuracy of ``score > threshold`` against the
    label the classifier learned (``win.target(label)``). The filter
    (:class:`~gaze_object_detector.core.flag_filter.FlagFilter`: every combination of
    :data:`FILTER_TAUS`, :data:`FILTER_HYSTERESIS` and :data:`FILTER_DURATIONS` for
    ``min_on_s`` and ``min_off_s``) is chosen by :func:`pick_filter`: the best per-frame
    balanced accuracy of the filtered flag among those flipping at most :data:`FLIP_RATIO`
    x as often as the frame truth, else the nearest the truth's rate. A given
    ``threshold`` (another rule's, e.g. ``adapt``'s) is kept and only the filter chosen.

    Returns:
        ``{'threshold': float, 'flag_filter': {'min_on_s', 'min_off_s', 'tau_s',
        'hysteresis'}, 'chosen_on': ...}``; ``chosen_on`` holds the figures of the choice
        and its rule (``flip_ratio``), with every
        :data:`~gaze_object_detector.core.metrics.METRICS` figure of the unfiltered flag at
        the threshold per window (``at_threshold``) and per frame (``frame_at_threshold``).
    """
    if threshold is None:
        threshold = best_threshold(win.target(label), score, DEFAULT_THRESHOLD)
    detected = score > threshold
    truth = win.frame_label.astype(bool)
    truth_flips = recording_flips(win.recording, win.t_end, truth)
    _, _, spec = pick_filter(_candidates(win, score, threshold, truth), truth_flips)
    flags = filter_flags(win.recording, win.t_end, score, threshold,
                         FlagFilter.from_dict(spec))
    return {'threshold': float(threshold),
            'flag_filter': {k: float(v) for k, v in spec.items()},
            'chosen_on': {'windows': int(len(win)),
                          'frame_balanced_accuracy': _frame_balanced(truth, flags),
                          'flips_per_min': recording_flips(win.recording, win.t_end, flags),
                          'truth_flips_per_min': float(truth_flips),
                          'flip_ratio': FLIP_RATIO,
                          # The unfiltered flag at the threshold, on the same scores.
                          'at_threshold': binary_metrics(win.label, detected, score),
                          'frame_at_threshold': binary_metrics(win.frame_label, detected,
                                                               score)}}
