"""A small compressed-sparse-row matrix for heatmap windows (NumPy only).

:class:`Csr` holds ``indptr``, ``indices``, ``data`` and ``shape`` like SciPy's
``csr_matrix``, with what the package needs: row slicing and selection, stacking, dense
conversion, row sums of squares and the column-compressed transpose the lean predictors
gather from. The learning layer converts it to SciPy where scikit-learn needs that
(``learning.sparse.to_scipy``); anything with the same four attributes (a SciPy CSR matrix)
is accepted by :meth:`Csr.of`. Sums are accumulated in the order SciPy uses, so results are
the same bits as with SciPy.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

#: Row selection: an index array, a boolean mask or a slice.
RowSelection = ArrayLike | slice


@runtime_checkable
class SparseLike(Protocol):
    """A SciPy sparse matrix, as :meth:`Csr.of` recognises it (without importing SciPy)."""

    indptr: NDArray[np.integer]
    indices: NDArray[np.integer]

    def tocsr(self) -> ScipyCsr:
        """Return the matrix in CSR form."""


class ScipyCsr(SparseLike, Protocol):
    """The members of SciPy's CSR matrix that :meth:`Csr.of` reads."""

    data: NDArray[np.floating]
    shape: tuple[int, int]
    has_sorted_indices: bool
    has_canonical_format: bool

    def copy(self) -> ScipyCsr:
        """Return a copy."""

    def sum_duplicates(self) -> None:
        """Sort the indices and sum duplicate entries, in place."""


@dataclasses.dataclass(frozen=True, eq=False)
class Csr:
    """Rows of a sparse matrix in CSR form (indices sorted and unique within each row).

    Attributes:
        indptr: int64 ``(n_rows + 1,)``, row ``i`` is ``indptr[i]:indptr[i + 1]``.
        indices: Column of each entry (int32 or int64).
        data: Value of each entry.
        shape: ``(n_rows, n_cols)``.
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.integer]
    data: NDArray[np.floating]
    shape: tuple[int, int]

    @classmethod
    def of(cls, X: Csr | SparseLike | ArrayLike, dtype: DTypeLike | None = None) -> Csr:
        """Return ``X`` (a Csr, a SciPy CSR matrix or a 2D dense array) as a Csr."""
        if isinstance(X, Csr):
            return X if dtype is None or X.data.dtype == dtype else X.astype(dtype)
        if isinstance(X, SparseLike):   # indptr, indices and tocsr, as SciPy's matrices
            mat = X.tocsr()
            if not mat.has_sorted_indices or not mat.has_canonical_format:
                mat = mat.copy()
                mat.sum_duplicates()
            data = mat.data if dtype is None else mat.data.astype(dtype)
            return cls(np.asarray(mat.indptr, np.int64), np.asarray(mat.indices), data,
                       (int(mat.shape[0]), int(mat.shape[1])))
        return cls.from_dense(np.asarray(X), dtype)

    @classmethod
    def from_dense(cls, X: ArrayLike, dtype: DTypeLike | None = None) -> Csr:
        """Non-zero entries of a 2D array (row-major order)."""
        X = np.atleast_2d(np.asarray(X))
        rows, cols = np.nonzero(X)
        data = X[rows, cols]
        indptr = np.zeros(X.shape[0] + 1, np.int64)
        np.cumsum(np.bincount(rows, minlength=X.shape[0]), out=indptr[1:])
        return cls(indptr, cols.astype(np.int32), data if dtype is None else data.astype(dtype),
                   (int(X.shape[0]), int(X.shape[1])))

    @classmethod
    def empty(cls, n_cols: int, dtype: DTypeLike = np.float32) -> Csr:
        """Return a matrix with no rows."""
        return cls(np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0, dtype),
                   (0, int(n_cols)))

    @classmethod
    def from_arrays(cls, indptr: ArrayLike, indices: ArrayLike, data: ArrayLike,
                    shape: ArrayLike) -> Csr:
        """Build from stored arrays and check them (raises ``ValueError``)."""
        shape = tuple(int(v) for v in np.asarray(shape).ravel())
        if len(shape) != 2 or min(shape) < 0:
            raise ValueError(f'sparse shape {shape} is not (rows, columns)')
        indptr = np.asarray(indptr)
        indices = np.asarray(indices)
        data = np.asarray(data)
        if indptr.ndim != 1 or indices.ndim != 1 or data.ndim != 1:
            raise ValueError('sparse arrays must be one-dimensional')
        if not (np.issubdtype(indptr.dtype, np.integer)
                and np.issubdtype(indices.dtype, np.integer)):
            raise ValueError('sparse index arrays must be integers')
        if len(indptr) != shape[0] + 1 or len(indices) != len(data):
            raise ValueError(f'sparse arrays do not fit shape {shape}')
        indptr = indptr.astype(np.int64)
        if indptr[0] != 0 or indptr[-1] != len(data) or (np.diff(indptr) < 0).any():
            raise ValueError('sparse row pointers are not increasing from 0 to the entries')
        if len(indices) and (indices.min() < 0 or indices.max() >= shape[1]):
            raise ValueError(f'a sparse column index is outside 0..{shape[1] - 1}')
        step = np.diff(indices.astype(np.int64))
        row_start = np.zeros(len(indices), bool)
        row_start[indptr[:-1][np.diff(indptr) > 0]] = True
        if len(step) and (step[~row_start[1:]] <= 0).any():
            raise ValueError('sparse column indices are not sorted and unique within rows')
        return cls(indptr, indices, data, (shape[0], shape[1]))

    def __len__(self) -> int:
        """Return the number of rows."""
        return self.shape[0]

    @property
    def nnz(self) -> int:
        """Number of stored entries."""
        return int(self.indptr[-1])

    @property
    def dtype(self) -> np.dtype:
        """Return the dtype of the values."""
        return self.data.dtype

    def astype(self, dtype: DTypeLike) -> Csr:
        """Return same entries with values cast to ``dtype``."""
        return Csr(self.indptr, self.indices, self.data.astype(dtype), self.shape)

    def row(self, i: int) -> tuple[NDArray[np.integer], NDArray[np.floating]]:
        """Row ``i`` as ``(indices, values)``."""
        a, b = int(self.indptr[i]), int(self.indptr[i + 1])
        return self.indices[a:b], self.data[a:b]

    def take(self, rows: RowSelection) -> Csr:
        """Rows selected by an index array, a boolean mask or a slice."""
        if isinstance(rows, slice):
            rows = np.arange(self.shape[0])[rows]
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        rows = rows.astype(np.int64).ravel()
        starts, ends = self.indptr[rows], self.indptr[rows + 1]
        lens = ends - starts
        indptr = np.zeros(len(rows) + 1, np.int64)
        np.cumsum(lens, out=indptr[1:])
        pos = np.repeat(starts - indptr[:-1], lens) + np.arange(int(indptr[-1]))
        return Csr(indptr, self.indices[pos], self.data[pos], (len(rows), self.shape[1]))

    def __getitem__(self, rows: int | np.integer | RowSelection) -> Csr:
        """Row selection (``X[i]`` is a one-row matrix, as with SciPy)."""
        if isinstance(rows, (int, np.integer)):
            i = int(rows) + (self.shape[0] if rows < 0 else 0)
            if not 0 <= i < self.shape[0]:
                raise IndexError(f'row {rows} of {self.shape[0]}')
            return self.take([i])
        return self.take(rows)

    def toarray(self) -> NDArray[np.floating]:
        """Dense ``(n_rows, n_cols)`` array."""
        out = np.zeros(self.shape, self.data.dtype)
        rows = np.repeat(np.arange(self.shape[0]), np.diff(self.indptr))
        out[rows, self.indices] = self.data
        return out

    def row_ids(self) -> NDArray[np.intp]:
        """Row of each stored entry."""
        return np.repeat(np.arange(self.shape[0]), np.diff(self.indptr))

    def row_sums(self, data: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
        """Sum of each row (of ``data`` in place of the values), in the values' dtype.

        Summed per row with ``np.add.reduceat`` over the non-empty rows, as SciPy does.
        """
        data = self.data if data is None else data
        out = np.zeros(self.shape[0], data.dtype)
        rows = np.flatnonzero(np.diff(self.indptr))
        if rows.size:
            out[rows] = np.add.reduceat(data, self.indptr[rows])
        return out

    def row_sqnorms(self) -> NDArray[np.floating]:
        """Sum of squares of each row (:meth:`row_sums` of the squared values)."""
        return self.row_sums(self.data * self.data)

    def scale_columns(self, scale: NDArray[np.floating]) -> Csr:
        """Every entry multiplied by its column's ``scale`` (zero products dropped)."""
        data = self.data * scale[self.indices]
        keep = data != 0
        if keep.all():
            return Csr(self.indptr, self.indices, data, self.shape)
        indptr = np.zeros_like(self.indptr)
        np.cumsum(np.bincount(self.row_ids()[keep], minlength=self.shape[0]), out=indptr[1:])
        return Csr(indptr, self.indices[keep], data[keep], self.shape)

    def transpose_csc(self) -> tuple[NDArray[np.int64], NDArray[np.intp], NDArray[np.floating]]:
        """Column-compressed form: ``(col_ptr, row_of_entry, value)``, rows ascending."""
        order = np.argsort(self.indices, kind='stable')
        col_ptr = np.zeros(self.shape[1] + 1, np.int64)
        np.cumsum(np.bincount(self.indices, minlength=self.shape[1]), out=col_ptr[1:])
        return col_ptr, self.row_ids()[order], self.data[order]

    @staticmethod
    def vstack(parts: list[Csr], n_cols: int | None = None) -> Csr:
        """Stack matrices with the same number of columns."""
        if not parts:
            if n_cols is None:
                raise ValueError('vstack of no matrices needs n_cols')
            return Csr.empty(n_cols)
        cols = parts[0].shape[1]
        if any(p.shape[1] != cols for p in parts):
            raise ValueError('vstack: matrices differ in columns')
        offsets = np.cumsum([0] + [p.nnz for p in parts[:-1]])
        indptr = np.concatenate([np.zeros(1, np.int64)] + [
            p.indptr[1:] + off for p, off in zip(parts, offsets)])
        return Csr(indptr, np.concatenate([p.indices for p in parts]),
                   np.concatenate([p.data for p in parts]),
                   (sum(p.shape[0] for p in parts), cols))


def append_columns(X: Csr, dense: NDArray[np.generic]) -> Csr:
    """Return ``X`` with the non-zero entries of ``dense`` (one row per row) as new columns."""
    n, width = X.shape
    e_rows, e_cols = np.nonzero(dense)
    rows = np.concatenate([np.repeat(np.arange(n), np.diff(X.indptr)), e_rows])
    order = np.argsort(rows, kind='stable')   # per row: the cells, then the new columns
    indices = np.concatenate([X.indices.astype(np.int32), (e_cols + width).astype(np.int32)])
    data = np.concatenate([X.data, dense[e_rows, e_cols].astype(X.data.dtype)])
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return Csr(indptr, indices[order], data[order], (n, width + dense.shape[1]))
