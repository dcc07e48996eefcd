"""Gaussian-process regression (``fitrgp``: subset-of-data active set, squared exponential).

Regression only; see ``learning.estimators.SubsetGPR``. Lean form: ``core.predict.kernel``
(the active set and ``alpha_``).
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.learning.methods.common import kernel_model, step
from gaze_object_detector.learning.registry import Estimator
import numpy as np

ROLES = ('regressor',)
PARAMS: dict[str, dict[str, dict[str, Any]]] = {
    'paper': {'regressor': {'active_set_size': 2000}},
    'tuned': {'regressor': {'active_set_size': 2000}},
}


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
    """Return the pipeline of one SubsetGPR (all four outputs share one kernel)."""
    from sklearn.pipeline import Pipeline

    from gaze_object_detector.learning.estimators import SubsetGPR

    return Pipeline([('gpr', SubsetGPR(active_set_size=params['active_set_size'],
                                       random_state=random_state))])


def export(fitted: Estimator, n_features: int) -> ExportedModel:
    """Return the active set, ``alpha_`` and the kernel's terms (lean kind ``kernel``)."""
    est = step(fitted, 'gpr')
    gpr = est.gpr_
    k1 = gpr.kernel_.k1
    n_out = 1 if gpr.alpha_.ndim == 1 else gpr.alpha_.shape[1]
    alpha = np.asarray(gpr.alpha_, np.float64).reshape(len(gpr.alpha_), n_out)
    ystd = np.broadcast_to(np.asarray(gpr._y_train_std, np.float64), (n_out,))
    ymean = np.broadcast_to(np.asarray(gpr._y_train_mean, np.float64), (n_out,))
    terms = {'gamma': [float(k1.k2.gamma)] * n_out,
             'constant': [float(k1.k1.constant_value)] * n_out, 'intercept': [0.0] * n_out,
             'y_scale': list(ystd), 'y_offset': list(ymean)}
    return kernel_model(est.X_active_, alpha, terms, None, False, 'gpr')
