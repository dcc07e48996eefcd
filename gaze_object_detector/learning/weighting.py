"""Fitting with per-window weights, and a fit that reuses a stateless feature transform.

``adapt`` counts each user window ``weight`` times a prior window. Where the estimator (or
a pipeline's last step) takes ``sample_weight`` (the forests, the SVMs), the weight is
passed as that: no row is copied, so any weight costs the same memory. Otherwise (k-NN,
GPR) the rows are repeated, and a fit that would need more than :data:`MAX_REPEAT_BYTES`
of repeated rows is refused with one error naming the weight and the size. No ROS.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from gaze_object_detector.core.errors import ModelError
import numpy as np

#: Most bytes of repeated training rows a fit without ``sample_weight`` may build.
MAX_REPEAT_BYTES = 2_000_000_000


def _weight_param(est: Any) -> str | None:
    """Return the fit keyword that carries sample weights to ``est``, or None if it takes none."""
    from sklearn.pipeline import Pipeline
    from sklearn.utils.validation import has_fit_parameter

    if isinstance(est, Pipeline):
        name, last = est.steps[-1]
        return f'{name}__sample_weight' if has_fit_parameter(last, 'sample_weight') else None
    return 'sample_weight' if has_fit_parameter(est, 'sample_weight') else None


def _nbytes(X: Any) -> int:
    if hasattr(X, 'data') and hasattr(X, 'indices'):
        return int(X.data.nbytes + X.indices.nbytes + X.indptr.nbytes)
    return int(np.asarray(X).nbytes)


def fit_weighted(est: Any, X: Any, y: np.ndarray, weight: np.ndarray | None) -> Any:
    """Fit ``est`` on rows ``X``, ``y``, row ``i`` counting ``weight[i]`` times; return it.

    Raises:
        ModelError: the estimator takes no sample weights and repeating the rows would
            need more than :data:`MAX_REPEAT_BYTES`.
    """
    if weight is None or np.all(weight == 1):
        return est.fit(X, y)
    param = _weight_param(est)
    if param is not None:
        return est.fit(X, y, **{param: np.asarray(weight, np.float64)})
    counts = np.rint(weight).astype(np.int64)
    need = _nbytes(X) / max(len(y), 1) * float(counts.sum())
    if need > MAX_REPEAT_BYTES:
        raise ModelError(
            f'{type(est).__name__} takes no sample weights, so weighted rows are repeated: '
            f'{int(counts.sum()):_} rows (weight up to {int(counts.max()):_}) would take about '
            f'{need / 1e9:.1f} GB, more than the {MAX_REPEAT_BYTES / 1e9:g} GB allowed; '
            'give a smaller --weight')
    rows = np.repeat(np.arange(len(y)), counts)
    return est.fit(X[rows], y[rows])


@dataclasses.dataclass
class Prepared:
    """Rows ready for many fits of one recipe: a stateless head applied once.

    When ``est`` is a pipeline whose steps before the last learn nothing (scikit-learn's
    ``requires_fit`` tag is False, e.g. ``HeatmapMoments``), ``features`` holds their output
    for every row and each fit trains only the last step; otherwise ``features`` is ``X``
    and each fit trains the whole pipeline. The results are the same either way.
    """

    template: Any
    features: Any
    head: Any | None

    @classmethod
    def of(cls, est: Any, X: Any) -> Prepared:
        """Apply ``est``'s stateless head (if it has one) to ``X`` once."""
        from sklearn.pipeline import Pipeline
        from sklearn.utils import get_tags

        if isinstance(est, Pipeline) and len(est.steps) > 1 and all(
                not get_tags(step).requires_fit for _, step in est.steps[:-1]):
            head = est[:-1]
            return cls(est, head.transform(X), head)
        return cls(est, X, None)

    def fit(self, rows: np.ndarray, y: np.ndarray, weight: np.ndarray | None) -> Any:
        """Fit a fresh copy of the recipe on ``rows``; return it as a whole pipeline."""
        from sklearn.base import clone
        from sklearn.pipeline import Pipeline

        if self.head is None:
            return fit_weighted(clone(self.template), self.features[rows], y, weight)
        name, last = self.template.steps[-1]
        fitted = fit_weighted(clone(last), self.features[rows], y, weight)
        return Pipeline([*self.head.steps, (name, fitted)])

    def scoring(self, fitted: Any, rows: np.ndarray) -> tuple[Any, Any]:
        """Return (estimator, inputs) that score ``rows`` with a model from :meth:`fit`."""
        if self.head is None:
            return fitted, self.features[rows]
        return fitted.steps[-1][1], self.features[rows]
