"""Honest figures of a binary detector: baseline, balanced accuracy, ROC AUC, stability.

Every accuracy the package reports sits beside the majority baseline (the accuracy of always
answering the more frequent class), the balanced accuracy (mean of the recall of each
class), the ROC AUC of the scores (rank formula, ties counted one half) and the precision
and recall of class 1 at the operating point. :func:`flips_per_minute` counts how often a
flag over time changes its value. Pure NumPy; the learning layer and the demo use it.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Names of :func:`binary_metrics`, in order.
METRICS = ('accuracy', 'majority', 'balanced_accuracy', 'roc_auc', 'precision', 'recall')


def _binary(values: ArrayLike, what: str) -> NDArray[np.bool_]:
    arr = np.asarray(values).ravel()
    if arr.dtype == bool:
        return arr
    if arr.size and not np.isin(arr, (0, 1)).all():
        raise ValueError(f'{what} must be 0/1 or boolean, got values {np.unique(arr)[:5]}')
    return arr.astype(bool)


def roc_auc(truth: ArrayLike, score: ArrayLike) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative), ties 1/2.

    Computed with the rank (Mann-Whitney) formula on mid-ranks. NaN when one class is absent.
    """
    y = _binary(truth, 'truth')
    s = np.asarray(score, dtype=np.float64).ravel()
    if s.shape != y.shape:
        raise ValueError(f'truth has {y.size} values, score {s.size}')
    n_pos = int(y.sum())
    n_neg = y.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return math.nan
    order = np.argsort(s, kind='mergesort')
    sorted_s = s[order]
    # Mid-ranks (1-based) of tied runs.
    starts = np.flatnonzero(np.r_[True, sorted_s[1:] != sorted_s[:-1]])
    ends = np.r_[starts[1:], s.size]
    mid = (starts + ends + 1) / 2.0
    ranks = np.empty(s.size)
    ranks[order] = np.repeat(mid, ends - starts)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def _ratio(num: float, den: float) -> float:
    return num / den if den else math.nan


def binary_metrics(truth: ArrayLike, detected: ArrayLike,
                   score: ArrayLike | None = None) -> dict[str, float]:
    """Accuracy, majority baseline, balanced accuracy, ROC AUC, precision and recall.

    Args:
        truth: 0/1 (or boolean) per item.
        detected: The detector's 0/1 answer per item (the operating point).
        score: The detector's score per item (higher = more likely 1); None: AUC is NaN.

    Returns:
        ``{name: value}`` for every name of :data:`METRICS`; NaN where undefined (no item,
        a class absent, nothing detected).
    """
    y = _binary(truth, 'truth')
    d = _binary(detected, 'detected')
    if d.shape != y.shape:
        raise ValueError(f'truth has {y.size} values, detected {d.size}')
    n = y.size
    tp = int((y & d).sum())
    tn = int((~y & ~d).sum())
    pos = int(y.sum())
    neg = n - pos
    recall = _ratio(tp, pos)
    specificity = _ratio(tn, neg)
    return {
        'accuracy': _ratio(tp + tn, n),
        'majority': _ratio(max(pos, neg), n),
        'balanced_accuracy': (recall + specificity) / 2.0,
        'roc_auc': roc_auc(y, score) if score is not None else math.nan,
        'precision': _ratio(tp, int(d.sum())),
        'recall': recall,
    }


def flips_per_minute(t_ns: ArrayLike, flag: ArrayLike) -> float:
    """Return changes of a flag per minute (times in ns, sorted; NaN for < 2 samples)."""
    t = np.asarray(t_ns, dtype=np.int64).ravel()
    f = _binary(flag, 'flag')
    if t.size < 2 or t[-1] <= t[0]:
        return math.nan
    flips = int((f[1:] != f[:-1]).sum())
    return flips / ((int(t[-1]) - int(t[0])) / 60e9)


def pooled_flips_per_minute(segments: Sequence[tuple[ArrayLike, ArrayLike]]) -> float:
    """Return flips per minute over several sequences (e.g. one per recording), pooled."""
    flips, minutes = 0, 0.0
    for t_ns, flag in segments:
        t = np.asarray(t_ns, dtype=np.int64).ravel()
        f = _binary(flag, 'flag')
        if t.size < 2:
            continue
        flips += int((f[1:] != f[:-1]).sum())
        minutes += (int(t[-1]) - int(t[0])) / 60e9
    return flips / minutes if minutes > 0 else math.nan


def best_threshold(truth: ArrayLike, score: ArrayLike, default: float = 0.5) -> float:
    """Return the threshold ``t`` maximising balanced accuracy of ``score > t``.

    Candidates are midpoints between neighbouring distinct scores (and below/above all);
    among equally good ones the one nearest ``default``. Returns ``default`` when one class
    is absent.
    """
    y = _binary(truth, 'truth')
    s = np.asarray(score, dtype=np.float64).ravel()
    pos = int(y.sum())
    neg = y.size - pos
    if pos == 0 or neg == 0:
        return float(default)
    order = np.argsort(s, kind='mergesort')
    s_sorted, y_sorted = s[order], y[order]
    uniq_end = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])  # last of each run
    # Threshold between run i and i+1: everything up to run i is answered 0.
    neg_below = np.cumsum(~y_sorted)[uniq_end]
    pos_above = pos - np.cumsum(y_sorted)[uniq_end]
    u = s_sorted[uniq_end]
    cuts = np.r_[u[0] - 1.0, (u[:-1] + u[1:]) / 2.0, u[-1]]
    tnr = np.r_[0, neg_below] / neg
    tpr = np.r_[pos, pos_above] / pos
    bal = (tnr + tpr) / 2.0
    best = np.flatnonzero(bal >= bal.max() - 1e-12)
    return float(cuts[best[np.argmin(np.abs(cuts[best] - default))]])
