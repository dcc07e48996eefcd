"""``adapt``'s choices on the user's out-of-fold scores: the user weight and the operating rule.

Every candidate weight (:data:`CANDIDATE_WEIGHTS`, and :data:`USER_ONLY`: the user's windows
alone, no prior) gets out-of-fold scores on the user's folds; ``--weight auto`` keeps the
one with the best pooled frame ROC AUC. Three threshold rules are compared on how they hold
over time (:func:`later_blocks`): each is chosen, with its flag filter, on the folds before a
block (in time) and its published flag scored on that block. No ROS.
"""

from __future__ import annotations

import math
from typing import Any

from gaze_object_detector.core.flag_filter import DEFAULT_THRESHOLD
from gaze_object_detector.core.metrics import best_threshold
import numpy as np

#: ``--weight auto``'s candidates (each user window counts this many prior windows).
CANDIDATE_WEIGHTS = (1, 3, 10, 30, 100)
#: The candidate "user only": the recipe fitted on the user's windows alone.
USER_ONLY = 0
#: Threshold rules compared on later blocks (:func:`rule_threshold`).
RULES = ('balanced accuracy', 'base rate', 'Platt')


def weight_name(weight: int) -> str:
    """Return a candidate's name in tables: ``10`` or ``user only``."""
    return 'user only' if weight == USER_ONLY else str(weight)


def auc(truth: np.ndarray, score: np.ndarray) -> float:
    """ROC AUC (NaN with one class only)."""
    from sklearn.metrics import roc_auc_score

    truth = np.asarray(truth, bool)
    if truth.all() or not truth.any() or not np.isfinite(score).all():
        return math.nan
    return float(roc_auc_score(truth, score))


def balanced(truth: np.ndarray, flag: np.ndarray) -> float:
    """Balanced accuracy of ``flag`` (NaN with one class only)."""
    truth, flag = np.asarray(truth, bool), np.asarray(flag, bool)
    if truth.all() or not truth.any():
        return math.nan
    return float(0.5 * ((flag & truth).mean() / truth.mean()
                        + (~flag & ~truth).mean() / (~truth).mean()))


def rule_threshold(rule: str, truth: np.ndarray, score: np.ndarray) -> float | None:
    """Return the threshold on ``score`` that ``rule`` picks from ``truth``; None if it cannot.

    ``balanced accuracy``: the threshold that maximises it. ``base rate``: the one that
    flags the user's share of object frames. ``Platt``: a logistic calibration of the
    score's logit, cut where the calibrated probability equals the base rate (the
    balanced-accuracy optimum of a calibrated score); None when the fitted slope is not
    positive (the scores rank backwards).
    """
    truth = np.asarray(truth, bool)
    share = float(truth.mean()) if len(truth) else math.nan
    if not len(truth) or share in (0.0, 1.0):
        return None
    if rule == 'balanced accuracy':
        return best_threshold(truth, score, DEFAULT_THRESHOLD)
    if rule == 'base rate':
        return float(np.quantile(score, 1.0 - share))
    from sklearn.linear_model import LogisticRegression

    z = np.log(np.clip(score, 1e-6, 1 - 1e-6) / np.clip(1 - score, 1e-6, 1)).reshape(-1, 1)
    fit = LogisticRegression(C=1e6).fit(z, truth)
    slope, icpt = float(fit.coef_[0, 0]), float(fit.intercept_[0])
    if slope <= 0:
        return None
    cut = (math.log(share / (1 - share)) - icpt) / slope
    return float(1.0 / (1.0 + math.exp(-cut)))


def time_order(win: Any, folds: list[tuple[np.ndarray, np.ndarray]]) -> list[int]:
    """Fold indices in time order of their test windows (earliest first)."""
    return sorted(range(len(folds)), key=lambda i: float(np.min(win.t_end[folds[i][1]])))


def block_flags(win: Any, oof: np.ndarray, before: np.ndarray, test: np.ndarray,
                threshold: float, label: str) -> np.ndarray:
    """Return the published flag of ``test``: the filter chosen on ``before`` at ``threshold``.

    The flag filter is :func:`~.operating.choose_operating`'s (the flips rule) on the
    out-of-fold scores of ``before``, run over ``test`` in time order from a fresh state.
    """
    from gaze_object_detector.core.flag_filter import FlagFilter
    from gaze_object_detector.learning.operating import choose_operating, filter_flags

    spec = choose_operating(win.take(before), oof[before], label, threshold)['flag_filter']
    return filter_flags(win.recording[test], win.t_end[test], oof[test], threshold,
                        FlagFilter.from_dict(spec))


def later_blocks(win: Any, target: np.ndarray, oof: np.ndarray,
                 folds: list[tuple[np.ndarray, np.ndarray]], rule: str,
                 label: str = 'frame') -> list[float]:
    """Balanced accuracy (frame truth) on each later block of ``rule`` chosen on earlier ones.

    For the folds in time order, block ``j`` (from the second on) gets the published flag
    (:func:`block_flags`) at the threshold ``rule`` picks on the out-of-fold scores of
    blocks ``0 .. j-1``, with the flag filter chosen there too; NaN where it cannot pick
    (one class before ``j``) or block ``j`` has one class.
    """
    order = time_order(win, folds)
    out = []
    for j in range(1, len(order)):
        before = np.concatenate([folds[i][1] for i in order[:j]])
        test = folds[order[j]][1]
        t = rule_threshold(rule, target[before], oof[before])
        out.append(math.nan if t is None else balanced(
            win.frame_label[test].astype(bool), block_flags(win, oof, before, test, t, label)))
    return out


def best_rule(win: Any, target: np.ndarray, oof: np.ndarray,
              folds: list[tuple[np.ndarray, np.ndarray]],
              label: str = 'frame') -> tuple[str, dict[str, float]]:
    """Return the rule whose later-block balanced accuracy is best (mean), and every rule's mean.

    With fewer than two blocks (or no figure at all) the balanced-accuracy rule.
    """
    means = {}
    for rule in RULES:
        values = [v for v in later_blocks(win, target, oof, folds, rule, label)
                  if not math.isnan(v)]
        means[rule] = float(np.mean(values)) if values else math.nan
    known = {r: m for r, m in means.items() if not math.isnan(m)}
    return (max(known, key=lambda r: (known[r], -RULES.index(r))) if known
            else RULES[0]), means


def choose_weight(truth: np.ndarray, oofs: dict[int, np.ndarray],
                  rows: np.ndarray | None = None) -> int:
    """Return the candidate with the best pooled frame AUC on ``rows`` (ties: the first listed)."""
    sel = slice(None) if rows is None else rows
    figures = {w: auc(truth[sel], s[sel]) for w, s in oofs.items()}
    known = {w: a for w, a in figures.items() if not math.isnan(a)}
    if not known:
        return next(iter(oofs))
    order = list(oofs)
    return max(known, key=lambda w: (known[w], -order.index(w)))
