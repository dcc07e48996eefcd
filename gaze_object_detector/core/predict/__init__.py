"""Lean predict: exported models evaluated with NumPy alone (no scikit-learn, no pickle).

One module per model family; :data:`KINDS` maps a bundle's ``kind`` to its predictor class
(``knn``: :mod:`.knn`, ``forest``: :mod:`.forest` (also on heatmap moments, :mod:`.moments`),
``kernel``: :mod:`.kernel` (SVM and Gaussian process)). Adding a family is one module plus
one line here. See :mod:`.base` for the interface every predictor offers.
"""

from __future__ import annotations

from gaze_object_detector.core.predict.base import ExportedModel, LeanModel
from gaze_object_detector.core.predict.forest import LeanForest
from gaze_object_detector.core.predict.kernel import LeanKernel
from gaze_object_detector.core.predict.knn import LeanKNN
from gaze_object_detector.core.predict.moments import heatmap_moments, moment_names, moments_of

KINDS: dict[str, type[LeanModel]] = {cls.KIND: cls for cls in (LeanKNN, LeanForest,
                                                               LeanKernel)}

__all__ = ['ExportedModel', 'heatmap_moments', 'KINDS', 'lean_model', 'LeanModel', 'moment_names',
           'moments_of']


def lean_model(model: ExportedModel, n_features: int) -> LeanModel:
    """Build the lean predictor of an exported model (kind, classifier, params, arrays).

    Raises:
        ValueError: unknown kind or inconsistent arrays (callers wrap it in BundleError).
    """
    kind = model.get('kind')
    cls = KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ValueError(f'unknown model kind {kind!r}; known: {sorted(KINDS)}')
    if not isinstance(model.get('arrays'), dict):
        raise ValueError('model arrays missing')
    if model.get('n_features') not in (None, n_features):   # bundles store it: grid check
        raise ValueError(f"the model was trained on {model['n_features']!r} features")
    return cls.from_arrays(model['arrays'], {'classifier': model.get('classifier'),
                                             'params': model.get('params') or {}}, n_features)
