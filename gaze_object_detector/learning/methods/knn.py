"""k nearest neighbours (MATLAB ``fitcknn`` / ``fitrknn`` defaults: 1 neighbour, Euclidean).

Lean form: ``core.predict.knn`` (the training rows and their labels or targets).
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.learning.methods.common import check_binary, csr_arrays, step
from gaze_object_detector.learning.registry import Estimator
import numpy as np

ROLES = ('classifier', 'regressor')
#: paper = MATLAB R2021b defaults; tuned = the best of SEARCH under grouped CV.
PARAMS: dict[str, dict[str, dict[str, Any]]] = {
    'paper': {'classifier': {'n_neighbors': 1, 'weights': 'uniform'},
              'regressor': {'n_neighbors': 1, 'weights': 'uniform'}},
    'tuned': {'classifier': {'n_neighbors': 45, 'weights': 'distance'},
              'regressor': {'n_neighbors': 45, 'weights': 'distance'}},
}


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
    """Return the scikit-learn pipeline (brute-force Euclidean neighbours)."""
    from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor
    from sklearn.pipeline import Pipeline

    cls = KNeighborsClassifier if role == 'classifier' else KNeighborsRegressor
    return Pipeline([('knn', cls(n_neighbors=params['n_neighbors'], weights=params['weights'],
                                 metric='euclidean', algorithm='brute', n_jobs=n_jobs))])


def export(fitted: Estimator, n_features: int) -> ExportedModel:
    """Return the training rows and labels/targets (lean kind ``knn``)."""
    est = step(fitted, 'knn')
    classifier = hasattr(est, 'classes_')
    if classifier:
        check_binary(est)
    y = est._y if classifier else np.asarray(est._y, np.float64).reshape(len(est._y), -1)
    arrays = csr_arrays('X_', est._fit_X)
    arrays['y'] = np.asarray(est.classes_[y] if classifier else y)
    if classifier:
        arrays['y'] = arrays['y'].astype(np.int64)
    return {'kind': 'knn', 'classifier': classifier, 'arrays': arrays,
            'params': {'k': int(est.n_neighbors), 'weights': str(est.weights)}}
