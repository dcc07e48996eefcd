"""A random forest on heatmap summary statistics (not in the paper).

The heatmap is first reduced to per-axis mean and spread, occupied cells, peak,
concentration and entropy (``core.predict.moments``); 20 trees of depth <= 10 cost 0.5
points of grouped accuracy against 30 of depth 12 and are 45 % faster. Both presets use the
same parameters. Lean form: ``core.predict.forest`` with ``features: moments``.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.learning.methods.common import check_binary, export_forests, step

ROLES = ('classifier', 'regressor')
_BEST = {'classifier': {'n_estimators': 20, 'min_samples_leaf': 20, 'max_depth': 10},
         'regressor': {'n_estimators': 20, 'min_samples_leaf': 10, 'max_depth': 10}}
PARAMS: dict[str, dict[str, dict[str, Any]]] = {'paper': _BEST, 'tuned': _BEST}


def cube(n_features: int) -> tuple[int, ...]:
    """Return the grid shape of a cubic 3D or square 2D heatmap of ``n_features`` cells."""
    for dims in (3, 2):
        g = round(n_features ** (1 / dims))
        if g ** dims == n_features:
            return (g,) * dims
    raise ModelError(f'moments: pass the grid shape for {n_features} cells')


def make(role: str, params: dict[str, Any], n_features: int, random_state: int = 0,
         n_jobs: int | None = None, shape: tuple[int, ...] | None = None) -> Any:
    """Return the pipeline: HeatmapMoments, then a random forest."""
    from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor
    from sklearn.pipeline import Pipeline

    from gaze_object_detector.learning.estimators import HeatmapMoments

    cls = RandomForestClassifier if role == 'classifier' else RandomForestRegressor
    return Pipeline([('moments', HeatmapMoments(tuple(shape or cube(n_features)))),
                     ('tree', cls(random_state=random_state, n_jobs=n_jobs, **params))])


def export(fitted: Any, n_features: int) -> dict[str, Any]:
    """Return the forest with the grid shape its moments need (lean kind ``forest``)."""
    shape = [int(v) for v in step(fitted, 'moments').shape]
    est = step(fitted, 'tree')
    params = {'features': 'moments', 'shape': shape}
    if hasattr(est, 'classes_'):
        check_binary(est)
        return export_forests([est], [[0, 1]], 2, True, params)
    return export_forests([est], [list(range(est.n_outputs_))], est.n_outputs_, False, params)
