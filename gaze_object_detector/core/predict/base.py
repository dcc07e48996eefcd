"""What every lean predictor shares: the input rows, distance queries, batching.

A lean predictor (one module per model family, listed in :data:`..KINDS`) has a ``KIND``
name, is built by ``from_arrays(arrays, meta, n_features)`` from a bundle's arrays and
``meta = {'classifier': bool, 'params': {...}}`` (keeping them as ``arrays``), and predicts
one window (``predict_sparse(idx, val)``) or many (``predict_batch(X)``, X dense or
:class:`~gaze_object_detector.core.sparse.Csr`). A classifier returns ``(score,
detected)``, a regressor the output vector(s). NumPy only.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, cast, NotRequired, TypedDict

from gaze_object_detector.core.sparse import Csr, SparseLike
import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

#: Windows as callers give them: a Csr, a SciPy CSR matrix or dense rows.
RowsIn = Csr | SparseLike | ArrayLike
#: Windows as the predictors work on them: a Csr or a 2D dense array.
Matrix = Csr | NDArray[np.floating]
FloatArray = NDArray[np.float64]
#: A classifier's output for many windows: ``(score, detected)``.
Scored = tuple[FloatArray, NDArray[np.bool_]]
#: ``predict_batch``: a classifier's :data:`Scored`, or a regressor's output rows.
BatchOut = Scored | FloatArray
#: ``predict_sparse``: a classifier's ``(score, detected)``, or a regressor's output vector.
OneOut = tuple[float, bool] | FloatArray


class ExportedModel(TypedDict):
    """A model in lean form: what a method's ``export`` returns and a bundle stores."""

    kind: str                             #: a key of :data:`..KINDS`
    classifier: bool
    params: dict[str, Any]                #: JSON values of the family (``k``, ``shape``, ...)
    arrays: dict[str, NDArray[np.generic]]
    n_features: NotRequired[int]          #: stored by bundles, checked when loading


class LeanModel:
    """Base of the lean predictors (see the module docstring)."""

    KIND = ''
    classifier: bool
    n_out: int
    nbytes: int

    def __init__(self, arrays: dict[str, NDArray[np.generic]], meta: dict[str, Any],
                 n_features: int) -> None:
        """Keep the arrays and parameters the model was built from."""
        self.arrays = dict(arrays)
        self.params = dict(meta.get('params') or {})
        self.classifier = bool(meta.get('classifier'))

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray[np.generic]], meta: dict[str, Any],
                    n_features: int) -> LeanModel:
        """Build from a bundle's arrays; raises ``ValueError``/``KeyError`` if they do not fit."""
        return cls(arrays, meta, n_features)

    def predict_sparse(self, idx: NDArray[np.intp], val: FloatArray) -> OneOut:
        """One window given by its non-zero cells."""
        raise NotImplementedError

    def predict_batch(self, X: RowsIn) -> BatchOut:
        """Many windows (dense or CSR)."""
        raise NotImplementedError

    def summary(self) -> str:
        """Short description."""
        return self.KIND


def as_rows(X: RowsIn, dtype: DTypeLike | None = None) -> Matrix:
    """Return a Csr (from a Csr or anything CSR-like) or a 2D dense array, as given otherwise."""
    if isinstance(X, Csr) or hasattr(X, 'indptr'):
        return Csr.of(X, dtype)
    dense = np.atleast_2d(np.asarray(X))
    return dense if dtype is None else dense.astype(dtype)


def stored_rows(arrays: dict[str, NDArray[np.generic]], prefix: str, n_features: int) -> Csr:
    """Rows a model stores as ``<prefix>data/indices/indptr/shape`` (float64)."""
    mat = Csr.from_arrays(arrays[f'{prefix}indptr'], arrays[f'{prefix}indices'],
                          arrays[f'{prefix}data'].astype(np.float64), arrays[f'{prefix}shape'])
    if mat.shape[1] != n_features:
        raise ValueError(f'stored rows have shape {mat.shape}, expected (n, {n_features})')
    return mat


def gather(indptr: NDArray[np.integer],
           idx: NDArray[np.integer]) -> tuple[NDArray[np.integer], NDArray[np.integer]]:
    """Positions of all entries of the compressed slices ``idx`` and each slice's length."""
    starts = indptr[idx]
    lens = indptr[idx + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, np.intp), lens
    offsets = np.repeat(starts - (np.cumsum(lens) - lens), lens)
    return offsets + np.arange(total), lens


def batch_rows(X: Matrix, chunk: int) -> Iterator[tuple[int, Matrix]]:
    """Consecutive blocks of at most ``chunk`` rows."""
    for start in range(0, X.shape[0], chunk):
        yield start, X[start:start + chunk]


def join_batches(parts: list[BatchOut], classifier: bool, n_out: int) -> BatchOut:
    """Concatenate per-batch outputs: (scores, labels) pairs, or regression rows."""
    if classifier:
        pairs = [p for p in parts if isinstance(p, tuple)]
        return (np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))
    rows = [p for p in parts if not isinstance(p, tuple)]
    return np.concatenate(rows).reshape(-1, n_out)


class Rows:
    """A fixed set of rows (training windows, support vectors) for distance queries.

    Products and sums follow the order of SciPy's compiled sparse loops (sequential, in
    entry order), so the distances are the same bits as computed with SciPy.
    """

    def __init__(self, mat: Csr) -> None:
        """Index ``mat`` by column for queries."""
        self.mat = mat
        self.n = mat.shape[0]
        self.sqnorm = mat.row_sqnorms()
        self.c_ptr, self.c_rows, self.c_data = mat.transpose_csc()
        self.nbytes = int(mat.data.nbytes * 2 + mat.indices.nbytes * 2 + self.sqnorm.nbytes)

    def dots(self, X: Csr) -> FloatArray:
        """Dense ``X @ mat.T`` (float64), in blocks of bounded size."""
        out = np.empty((X.shape[0], self.n))
        col_len = np.diff(self.c_ptr)
        pairs = np.bincount(X.row_ids(), weights=col_len[X.indices], minlength=X.shape[0])
        budget = 4_000_000
        cum = np.cumsum(pairs)
        start, m = 0, X.shape[0]
        while start < m:  # blocks of at most `budget` products and output cells
            base = cum[start - 1] if start else 0.0
            stop = int(np.searchsorted(cum, base + budget, side='right'))
            stop = min(max(stop, start + 1), start + max(1, budget // max(self.n, 1)), m)
            block = X.take(np.arange(start, stop))
            pos, lens = gather(self.c_ptr, block.indices.astype(np.intp))
            weights = self.c_data[pos] * np.repeat(block.data.astype(np.float64), lens)
            flat = np.repeat(block.row_ids() * self.n, lens) + self.c_rows[pos]
            out[start:stop] = np.bincount(flat, weights=weights,
                                          minlength=(stop - start) * self.n).reshape(
                                              stop - start, self.n)
            start = stop
        return out

    def sqdist_sparse(self, idx: NDArray[np.intp], val: FloatArray) -> FloatArray:
        """Squared distances of one window (its non-zero cells) to every row."""
        pos, lens = gather(self.c_ptr, idx)
        dot: FloatArray
        if pos.size:
            dot = cast(FloatArray, np.bincount(   # float64: it has weights
                self.c_rows[pos], weights=self.c_data[pos] * np.repeat(val, lens),
                minlength=self.n))
        else:
            dot = np.zeros(self.n)
        d2: FloatArray = self.sqnorm + float(val @ val) - 2.0 * dot
        np.maximum(d2, 0.0, out=d2)
        return d2

    def sqdist_batch(self, X: Matrix) -> FloatArray:
        """Squared distances of many windows (dense or Csr) to every row."""
        xx: NDArray[np.floating]
        if isinstance(X, Csr):
            dot = self.dots(X)
            xx = X.row_sqnorms()
        else:
            dot = self.dots(Csr.from_dense(X, np.float64))
            xx = np.einsum('ij,ij->i', X, X)
        d2: FloatArray = xx[:, None] + self.sqnorm[None, :] - 2.0 * dot
        np.maximum(d2, 0.0, out=d2)
        return d2
