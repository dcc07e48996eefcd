"""Conversion of core's :class:`~gaze_object_detector.core.sparse.Csr` rows for scikit-learn."""

from __future__ import annotations

from typing import overload, TypeVar

from gaze_object_detector.core.sparse import Csr
import scipy.sparse as sp

_Rows = TypeVar('_Rows')


@overload
def to_scipy(X: Csr) -> sp.csr_matrix: ...
@overload
def to_scipy(X: _Rows) -> _Rows: ...


def to_scipy(X: object) -> object:
    """Return a SciPy CSR matrix sharing the arrays of a Csr (anything else as given)."""
    if isinstance(X, Csr):
        return sp.csr_matrix((X.data, X.indices, X.indptr), shape=X.shape)
    return X
