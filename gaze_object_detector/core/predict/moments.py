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
from typing import Any

from gaze_object_detector.core.predict.base import as_rows
from gaze_object_detector.core.sparse import Csr
import numpy as np


def moment_names(dims: int) -> list[str]:
    """Names of the :func:`heatmap_moments` features for 2D or 3D heatmaps."""
    axes = 'xyz'[:dims]
    return ([f'mean_{a}' for a in axes] + [f'sd_{a}' for a in axes]
            + ['cells', 'peak', 'concentration', 'entropy'])


_TABLES: dict[tuple[int, ...], np.ndarray] = {}


def _moment_table(shape: tuple[int, ...]) -> np.ndarray:
    """Per cell: the centre of each axis in [0, 1] and its square, ``(n_cells, 2 * dims)``."""
    table = _TABLES.get(shape)
    if table is None:
        coords = np.unravel_index(np.arange(int(np.prod(shape))), shape)
        centres = [(c + 0.5) / n for c, n in zip(coords, shape)]
        table = np.ascontiguousarray(np.stack(centres + [c * c for c in centres], axis=1))
        _TABLES[shape] = table
    return table


def heatmap_moments(idx: np.ndarray, val: np.ndarray, shape: tuple[int, ...],
                    out: np.ndarray | None = None) -> np.ndarray:
    """Summary features of one heatmap given by its non-zero cells.

    Per axis the mean and standard deviation of the cell centre (in [0, 1] of the axis),
    then the number of occupied cells, the largest cell share, the sum of squared shares
    (concentration) and the entropy: ``2 * dims + 4`` float64 values (written into the
    first ``2 * dims + 4`` entries of ``out`` if given, which is returned).
    """
    dims = len(shape)
    val = np.asarray(val, np.float64)
    if out is None:
        out = np.zeros(2 * dims + 4)
    if val.size == 0:
        out[:2 * dims + 4] = 0.0
        return out
    m = (val @ _moment_table(shape)[idx]).tolist()
    # The same IEEE operations as NumPy's elementwise ones, on Python floats (cheaper for
    # a handful of values): sd = sqrt(max(E[c^2] - E[c]^2, 0)).
    sd = [math.sqrt(max(m2 - mean * mean, 0.0)) for mean, m2 in zip(m[:dims], m[dims:])]
    out[:2 * dims + 4] = m[:dims] + sd + [val.size, val.max(), val @ val,
                                          -(val @ np.log(val))]
    return out


def window_summary(idx: np.ndarray, val: np.ndarray, shape: tuple[int, ...],
                   n_events: int = 0) -> np.ndarray:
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


def moments_of(X: Any, shape: tuple[int, ...], n_events: int = 0) -> np.ndarray:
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
