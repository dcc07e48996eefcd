"""Bagged decision trees (Classification/Regression Learner "Bagged Trees").

MATLAB: 30 learners, every predictor at each split, minimum leaf size 1 (classification) or
8 (regression, one ensemble per response). ``tuned`` may fit one joint multi-output
ensemble. Lean form: ``core.predict.forest``.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.learning.methods.common import check_binary, export_forests, step
from gaze_object_detector.learning.registry import Estimator

ROLES = ('classifier', 'regressor')
PARAMS: dict[str, dict[str, dict[str, Any]]] = {
    'paper': {'classifier': {'n_estimators': 30, 'max_features': None, 'min_samples_leaf': 1},
              'regressor': {'n_estimators': 30, 'max_features': None, 'min_samples_leaf': 8,
                            'joint': False}},
    'tuned': {'classifier': {'n_estimators': 30, 'max_features': 'sqrt',
                             'min_samples_leaf': 40},
              'regressor': {'n_estimators': 30, 'max_features': 'sqrt', 'min_samples_leaf': 5,
                            'joint': True}},
}


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Estimator:
    """Return the scikit-learn pipeline (a random forest with bootstrap samples)."""
    from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor
    from sklearn.multioutput import MultiOutputRegressor
    from sklearn.pipeline import Pipeline

    cls = RandomForestClassifier if role == 'classifier' else RandomForestRegressor
    forest = cls(n_estimators=params['n_estimators'], max_features=params['max_features'],
                 min_samples_leaf=params['min_samples_leaf'], bootstrap=True,
                 random_state=random_state, n_jobs=n_jobs)
    if role == 'classifier' or params.get('joint'):
        return Pipeline([('tree', forest)])
    return Pipeline([('tree', MultiOutputRegressor(forest))])


def export(fitted: Estimator, n_features: int) -> ExportedModel:
    """All trees in one node numbering (lean kind ``forest``)."""
    est = step(fitted, 'tree')
    if hasattr(est, 'classes_'):
        check_binary(est)
        return export_forests([est], [[0, 1]], 2, classifier=True)
    if hasattr(est, 'estimators_') and hasattr(est, 'n_outputs_'):  # one joint forest
        return export_forests([est], [list(range(est.n_outputs_))], est.n_outputs_, False)
    n = len(est.estimators_)  # one forest per output (MultiOutputRegressor)
    return export_forests(est.estimators_, [[i] for i in range(n)], n, False)
