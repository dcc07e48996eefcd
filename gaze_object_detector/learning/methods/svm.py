"""Gaussian-kernel SVM (Classification Learner "Medium Gaussian SVM", ``fitrsvm``).

Standardised predictors (without centring: the RBF kernel ignores it), kernel scale
sqrt(P), so gamma = 1 / P; regression follows ``fitrsvm``'s box constraint and epsilon rule
(``learning.estimators.MatlabSVR``), one model per box target. Lean form:
``core.predict.kernel``.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.learning.methods.common import check_binary, kernel_model, step
from gaze_object_detector.learning.registry import Estimator
import numpy as np
import scipy.sparse as sp

ROLES = ('classifier', 'regressor')
PARAMS: dict[str, dict[str, dict[str, Any]]] = {
    'paper': {'classifier': {'C': 1.0, 'gamma_scale': 1.0},
              'regressor': {'C_scale': 1.0, 'gamma_scale': 1.0}},
    'tuned': {'classifier': {'C': 1.0, 'gamma_scale': 1.0},
              'regressor': {'C_scale': 1.0, 'gamma_scale': 1.0}},
}


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
    """Return the pipeline: StandardScaler, then SVC or one MatlabSVR per output."""
    from sklearn.multioutput import MultiOutputRegressor
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from gaze_object_detector.learning.estimators import MatlabSVR

    gamma = params['gamma_scale'] / n_features
    if role == 'classifier':
        model: Any = SVC(kernel='rbf', gamma=gamma, C=params['C'], cache_size=500)
    else:
        model = MultiOutputRegressor(MatlabSVR(gamma=gamma, C_scale=params['C_scale']))
    return Pipeline([('scale', StandardScaler(with_mean=False)), ('svm', model)])


def export(fitted: Estimator, n_features: int) -> ExportedModel:
    """Support vectors, dual coefficients and the per-cell scale (lean kind ``kernel``)."""
    scale = 1.0 / np.asarray(step(fitted, 'scale').scale_, np.float64)
    est = step(fitted, 'svm')
    if hasattr(est, 'classes_'):
        check_binary(est)
        coef = np.asarray(sp.csr_matrix(est.dual_coef_).toarray(), np.float64).T
        terms = {'gamma': [float(est._gamma)], 'constant': [1.0],
                 'intercept': [float(est.intercept_[0])], 'y_scale': [1.0], 'y_offset': [0.0]}
        return kernel_model(est.support_vectors_, coef, terms, scale, True, 'svc')
    svrs = [e.svr_ for e in est.estimators_]
    blocks = [sp.csr_matrix(s.support_vectors_, dtype=np.float64) for s in svrs]
    coef = np.zeros((sum(b.shape[0] for b in blocks), len(svrs)))
    row = 0
    for j, s in enumerate(svrs):
        k = blocks[j].shape[0]
        coef[row:row + k, j] = sp.csr_matrix(s.dual_coef_).toarray().ravel()
        row += k
    n = len(svrs)
    terms = {'gamma': [float(s._gamma) for s in svrs], 'constant': [1.0] * n,
             'intercept': [float(s.intercept_[0]) for s in svrs], 'y_scale': [1.0] * n,
             'y_offset': [0.0] * n}
    return kernel_model(sp.vstack(blocks), coef, terms, scale, False, 'svr')
