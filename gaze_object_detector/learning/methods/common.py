"""What the method modules share: parameter presets and the export to core's lean form.

Every exported model is ``{'kind', 'classifier', 'params', 'arrays'}``, the form that
:func:`gaze_object_detector.core.predict.lean_model` evaluates (``kind`` is a key of
``core.predict.KINDS``).
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.predict.base import ExportedModel
from gaze_object_detector.core.sparse import SparseLike
from gaze_object_detector.learning.registry import Estimator
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.sparse as sp


def preset_params(table: dict[str, dict[str, dict[str, Any]]], role: str, preset: str,
                  params: dict[str, Any] | None) -> dict[str, Any]:
    """Return the preset's parameters (``table[preset][role]``) updated by ``params``."""
    out = dict(table[preset][role])
    unknown = sorted(set(params or {}) - set(table['paper'][role]))
    if unknown:
        raise ModelError(f'unknown parameter(s) {unknown}; allowed: '
                         f'{sorted(table["paper"][role])}')
    out.update(params or {})
    return out


def step(pipeline: Estimator, name: str) -> Any:
    """Return the named step of a pipeline (ModelError if it has none of that name)."""
    named = getattr(pipeline, 'named_steps', {})
    if name not in named:
        raise ModelError(f'cannot export pipeline {describe_estimator(pipeline)}: no '
                         f'{name!r} step')
    return named[name]


def describe_estimator(est: object) -> str:
    """One-line description of a fitted or unfitted pipeline."""
    steps = getattr(est, 'steps', None)
    if steps is None:
        return type(est).__name__
    return ' -> '.join(f'{name}={type(s).__name__}' for name, s in steps)


def check_binary(est: Any) -> None:
    """Classifiers are exported for the classes [0, 1] only."""
    if list(est.classes_) != [0, 1]:
        raise ModelError(f'classifier classes must be [0, 1], got {list(est.classes_)}')


def csr_arrays(prefix: str, X: SparseLike | ArrayLike) -> dict[str, NDArray[np.generic]]:
    """Rows as ``<prefix>data/indices/indptr/shape`` arrays (sorted indices)."""
    mat = sp.csr_matrix(X, dtype=np.float64)
    mat.sort_indices()
    return {f'{prefix}data': mat.data, f'{prefix}indices': mat.indices.astype(np.int32),
            f'{prefix}indptr': mat.indptr.astype(np.int64),
            f'{prefix}shape': np.asarray(mat.shape, np.int64)}


def _tree_values(tree: Any, cols: list[int], n_out: int, classifier: bool) -> np.ndarray:
    val = np.zeros((tree.node_count, n_out))
    raw = tree.value[:, :, 0] if not classifier else tree.value[:, 0, :]
    if classifier:
        norm = raw.sum(axis=1, keepdims=True)
        norm[norm == 0.0] = 1.0
        val[:, :raw.shape[1]] = raw / norm
    else:
        val[:, cols] = raw[:, :len(cols)]
    return val


def export_forests(forests: list[Any], outputs: list[list[int]], n_out: int,
                   classifier: bool, params: dict[str, Any] | None = None) -> ExportedModel:
    """Concatenate scikit-learn trees into one pre-order node numbering (leaves: feature -1)."""
    left, right, feature, threshold, value, roots, tree_out = [], [], [], [], [], [], []
    offset = 0
    for forest, cols in zip(forests, outputs):
        for est in forest.estimators_:
            tree = est.tree_
            leaf = tree.children_left < 0
            left.append(np.where(leaf, -1, tree.children_left + offset))
            right.append(np.where(leaf, -1, tree.children_right + offset))
            feature.append(np.where(leaf, -1, tree.feature))
            threshold.append(np.where(leaf, 0.0, tree.threshold))
            value.append(_tree_values(tree, cols, n_out, classifier))
            roots.append(offset)
            mask = np.zeros(n_out, bool)
            mask[cols] = True
            tree_out.append(mask)
            offset += tree.node_count
    return {'kind': 'forest', 'classifier': classifier, 'params': dict(params or {}),
            'arrays': {
                'left': np.concatenate(left).astype(np.int32),
                'right': np.concatenate(right).astype(np.int32),
                'feature': np.concatenate(feature).astype(np.int32),
                'threshold': np.concatenate(threshold).astype(np.float64),
                'value': np.concatenate(value).astype(np.float64),
                'roots': np.asarray(roots, np.int32),
                'tree_outputs': np.asarray(tree_out, bool)}}


def kernel_model(prototypes: SparseLike | ArrayLike, coef: NDArray[np.float64],
                 terms: dict[str, list[float]], scale: NDArray[np.float64] | None,
                 classifier: bool, flavour: str) -> ExportedModel:
    """Return an RBF expansion; ``terms`` holds gamma, constant, intercept, y_scale, y_offset."""
    arrays = csr_arrays('P_', prototypes)
    arrays['coef'] = np.asarray(coef, np.float64)
    for name in ('gamma', 'constant', 'intercept', 'y_scale', 'y_offset'):
        arrays[name] = np.asarray(terms[name], np.float64)
    if scale is not None:
        arrays['scale'] = scale
    return {'kind': 'kernel', 'classifier': classifier, 'params': {'flavour': flavour},
            'arrays': arrays}
