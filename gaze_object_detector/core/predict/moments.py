"""Heatmap summary statistics (the ``moments`` features), shared by training and predict.

Per axis the mean and standard deviation of the cell centre, then the number of occupied
cells, the largest share, the concentration and the entropy. A window's summary
(:func:`window_summary`) is its moments followed by its eye-movement event columns (those
after the cells, ``FeatureConfig.n_events``; none without events). Training (the learning
layer's ``WindowSummary`` step) and the lean predict both call it, so their features are
the same bits. NumPy only.
"""

from __future__ import annotations

import math

from gaze_object_detector.core.predict.base import as_rows, FloatArray, RowsIn
from gaze_object_detector.core.sparse import Csr
import numpy as np
from numpy.typing import ArrayLike, NDArray


def moment_names(dims: int) -> list[str]:
    """Names of the :func:`heatmap_moments` features for 2D or 3D heatmaps."""
    axes = 'xyz'[:dims]
    return ([f'mean_{a}' for a in axes] + [f'sd_{a}' for a in axes]
            + ['cells', 'peak', 'concentration', 'entropy'])


_TABLES: dict[tuple[int, ...], FloatArray] = {}


def _moment_table(shape: tuple[int, ...]) -> FloatArray:
    """Per cell: the centre of each axis in [0, 1] and its square, ``(n_cells, 2 * dims)``."""
    table = _TABLES.get(shape)
    if table is None:
        coords = np.unravel_index(np.arange(int(np.prod(shape))), shape)
        centres = [(c + 0.5) / n for c, n in zip(coords, shape)]
        table = np.ascontiguousarray(np.stack(centres + [c * c for c in centres], axis=1))
        _TABLES[shape] = table
    return table


def moment_list(idx: NDArray[np.integer], val: FloatArray, shape: tuple[int, ...]) -> list[float]:
    """:func:`heatmap_moments` as a list (``val`` float64; the arithmetic of both)."""
    dims = len(shape)
    if val.size == 0:
        return [0.0] * (2 * dims + 4)
    m: list[float] = (val @ _moment_table(shape)[idx]).tolist()
    mean = m[:dims]
    # Elementwise IEEE operations and a correctly rounded sqrt: the same bits as NumPy's.
    sd = [math.sqrt(max(s2 - mu * mu, 0.0)) for s2, mu in zip(m[dims:], mean)]
    return mean + sd + [float(val.size), float(val.max()), float(val @ val),
                        -float(val @ np.log(val))]


def heatmap_moments(idx: NDArray[np.integer], val: ArrayLike, shape: tuple[int, ...],
                    out: FloatArray | None = None) -> FloatArray:
    """Summary features of one heatmap given by its non-zero cells.

    Per axis the mean and standard deviation of the cell centre (in [0, 1] of the axis),
    then the number of occupied cells, the largest cell share, the sum of squared shares
    (concentration) and the entropy: ``2 * dims + 4`` float64 values (written into the
    first ``2 * dims + 4`` entries of ``out`` if given, which is returned).
    """
    row = moment_list(idx, np.asarray(val, np.float64), shape)
    if out is None:
        return np.array(row, np.float64)
    out[:len(row)] = row
    return out


def window_summary(idx: NDArray[np.integer], val: NDArray[np.floating], shape: tuple[int, ...],
                   n_events: int = 0) -> FloatArray:
    """:func:`heatmap_moments` of the cells, then the ``n_events`` event columns (dense).

    ``idx`` sorted; entries at or past the cells (``prod(shape)``) are event columns.
    """
    if not n_events:
        return heatmap_moments(idx, val, shape)
    n_cells = math.prod(shape)
    n_mom = 2 * len(shape) + 4
    split = int(np.searchsorted(idx, n_cells))
    out = np.zeros(n_mom + n_events)
    out[idx[split:] - (n_cells - n_mom)] = val[split:]
    return heatmap_moments(idx[:split], val[:split], shape, out)


def moments_of(X: RowsIn, shape: tuple[int, ...], n_events: int = 0) -> FloatArray:
    """:func:`window_summary` of every row of a dense array, a Csr or a SciPy CSR matrix."""
    rows = as_rows(X, np.float64)
    if not isinstance(rows, Csr):
        rows = Csr.from_dense(rows, np.float64)
    ptr, ind, data = rows.indptr, rows.indices.astype(np.intp), rows.data
    out = []
    for i in range(rows.shape[0]):
        idx, val = ind[ptr[i]:ptr[i + 1]], data[ptr[i]:ptr[i + 1]]
        keep = val != 0
        if not keep.all():
            idx, val = idx[keep], val[keep]
        out.append(window_summary(idx, val, shape, n_events))
    return np.array(out).reshape(rows.shape[0], 2 * len(shape) + 4 + n_events)
