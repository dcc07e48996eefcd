"""Lean k nearest neighbours: squared distances ``||a||^2 + ||b||^2 - 2 a.b``.

The query's few non-zero cells are gathered from a column-compressed copy of the training
rows; ties at equal distance go to the lower training index. NumPy only.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import (as_rows, batch_rows, BatchOut, FloatArray,
                                                    join_batches, LeanModel, OneOut, Rows,
                                                    RowsIn, stored_rows)
import numpy as np
from numpy.typing import NDArray


def _nearest(d2: FloatArray, k: int) -> NDArray[np.intp]:
    """Return the k smallest values' indices, ties to the lower index, nearest first."""
    if k == 1:
        return np.array([int(np.argmin(d2))])
    part = np.argpartition(d2, k - 1)[:k]
    cand = np.flatnonzero(d2 <= d2[part].max())
    return cand[np.lexsort((cand, d2[cand]))[:k]]


def _nearest_batch(d2: FloatArray, k: int) -> NDArray[np.intp]:
    if k == 1:
        nearest: NDArray[np.intp] = np.argmin(d2, axis=1)[:, None]
        return nearest
    part = np.argpartition(d2, k - 1, axis=1)[:, :k]
    part.sort(axis=1)
    kth = np.take_along_axis(d2, part, axis=1).max(axis=1)
    order = np.argsort(np.take_along_axis(d2, part, axis=1), axis=1, kind='stable')
    nb = np.take_along_axis(part, order, axis=1)
    for row in np.flatnonzero((d2 <= kth[:, None]).sum(axis=1) > k):
        nb[row] = _nearest(d2[row], k)
    return nb


class LeanKNN(LeanModel):
    """k nearest neighbours (uniform or inverse-distance weights), Euclidean.

    Arrays: the training rows (``X_data/indices/indptr/shape``) and ``y``; params ``k`` and
    ``weights``. Ties at equal distance go to the lower training index.
    """

    KIND = 'knn'

    def __init__(self, arrays: dict[str, NDArray[np.generic]], meta: dict[str, Any],
                 n_features: int) -> None:
        """Build from exported arrays."""
        super().__init__(arrays, meta, n_features)
        params = self.params
        self.rows = Rows(stored_rows(arrays, 'X_', n_features))
        self.k = int(params['k'])
        self.weights = str(params['weights'])
        if not 1 <= self.k <= self.rows.n or self.weights not in ('uniform', 'distance'):
            raise ValueError(f'bad knn parameters k={self.k}, weights={self.weights!r}')
        y = np.asarray(arrays['y'])
        if self.classifier:
            self.y = (y.astype(np.int64) == 1).astype(np.float64)
            self.n_out = 1
        else:
            self.y = y.astype(np.float64).reshape(self.rows.n, -1)
            self.n_out = self.y.shape[1]
        if len(self.y) != self.rows.n:
            raise ValueError(f'{len(self.y)} labels for {self.rows.n} training rows')
        self.nbytes = self.rows.nbytes + self.y.nbytes

    def _weights(self, d2: FloatArray) -> FloatArray:
        if self.weights == 'uniform':
            return np.ones_like(d2)
        dist = np.sqrt(d2)
        with np.errstate(divide='ignore'):
            w: FloatArray = 1.0 / dist
        inf = np.isinf(w)
        if inf.ndim == 1 and inf.any():
            return inf.astype(np.float64)
        if inf.ndim == 2:
            rows = inf.any(axis=1)
            w[rows] = inf[rows]
        return w

    def _combine(self, y: FloatArray, w: FloatArray) -> BatchOut:
        if self.classifier:
            p1: FloatArray = (y * w).sum(axis=-1) / w.sum(axis=-1)
            p0 = ((1.0 - y) * w).sum(axis=-1) / w.sum(axis=-1)
            return p1, p1 > p0
        out: FloatArray
        if self.weights == 'uniform':
            out = y.mean(axis=-2)
        else:
            out = (y * w[..., None]).sum(axis=-2) / w.sum(axis=-1)[..., None]
        return out

    def predict_sparse(self, idx: NDArray[np.intp], val: FloatArray) -> OneOut:
        """One window given by its non-zero cells."""
        d2 = self.rows.sqdist_sparse(idx, val)
        nb = _nearest(d2, self.k)
        out = self._combine(self.y[nb], self._weights(d2[nb]))
        return (float(out[0]), bool(out[1])) if isinstance(out, tuple) else out

    def predict_batch(self, X: RowsIn) -> BatchOut:
        """Many windows (dense or CSR)."""
        chunk = max(1, 4_000_000 // max(self.rows.n, 1))
        parts = []
        for _start, rows in batch_rows(as_rows(X), chunk):
            d2 = self.rows.sqdist_batch(rows)
            nb = _nearest_batch(d2, self.k)
            parts.append(self._combine(self.y[nb], self._weights(
                np.take_along_axis(d2, nb, axis=1))))
        return join_batches(parts, self.classifier, self.n_out)

    def summary(self) -> str:
        """Short description."""
        return f'knn: k={self.k} {self.weights}, {self.rows.n} training rows'
