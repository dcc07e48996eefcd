"""Heatmap summary statistics (the ``moments`` features), shared by training and predict.

Per axis the mean and standard deviation of the cell centre, then the number of occupied
cells, the largest share, the concentration and the entropy. With ``depth='robust'`` (3D
only) the depth axis is summarised by robust statistics of its marginal instead of its mean
and standard deviation (:data:`ROBUST_DEPTH`): the median and the inter-quartile range of
the log depth of the cell centres, and the share of samples within a factor
:data:`NEAR_FACTOR` of the median depth, which a few wild depth samples move little; and
the cell statistics (cells, peak, concentration, entropy) are those of the image plane (the
x / y marginal), so depth noise, or a constant depth, does not change them. A
window's summary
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


#: The depth summaries: ``moments`` (mean and sd of the depth cell centre, as of the first
#: bundles; every bundle without ``depth_summary`` in its forest's params) or ``robust``.
DEPTH_SUMMARIES = ('moments', 'robust')
#: The ``robust`` depth features, after the x / y moments and the cell statistics.
ROBUST_DEPTH = ['median_log_z', 'iqr_log_z', 'near_median_z']
#: ``near_median_z``: the share of samples whose depth cell centre lies within this factor
#: of the median's (1.5: at 1.5 m the cells from 1.0 to 2.25 m).
NEAR_FACTOR = 1.5


def robust_depth(dims: int, depth: str) -> bool:
    """Whether ``depth`` (one of :data:`DEPTH_SUMMARIES`) asks for the robust depth features.

    Raises:
        ValueError: an unknown depth summary.
    """
    if depth not in DEPTH_SUMMARIES:
        raise ValueError(f'depth summary {depth!r}: use one of {", ".join(DEPTH_SUMMARIES)}')
    return depth == 'robust' and dims == 3


def moment_names(dims: int, depth: str = 'moments') -> list[str]:
    """Names of the :func:`heatmap_moments` features for 2D or 3D heatmaps."""
    axes = 'xy' if robust_depth(dims, depth) else 'xyz'[:dims]
    names = ([f'mean_{a}' for a in axes] + [f'sd_{a}' for a in axes]
             + ['cells', 'peak', 'concentration', 'entropy'])
    return names + ROBUST_DEPTH if robust_depth(dims, depth) else names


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


#: Windows with more occupied cells than this form their products in NumPy (one call for
#: all of them); fewer, in plain Python (a NumPy call costs more than the loop when it runs
#: cold, as at 200 Hz). Both give the same products, and the sums are exact either way.
NUMPY_FROM_CELLS = 24

_AXES: dict[tuple[int, ...], tuple[list[list[float]], list[list[float]]]] = {}


def _axis_centres(shape: tuple[int, ...]) -> tuple[list[list[float]], list[list[float]]]:
    """Per axis the cell centres in [0, 1] and their squares (the columns of the table)."""
    axes = _AXES.get(shape)
    if axes is None:
        centres = [[(c + 0.5) / n for c in range(n)] for n in shape]
        axes = _AXES[shape] = (centres, [[c * c for c in col] for col in centres])
    return axes


def _products(cells: list[int], shares: list[float], shape: tuple[int, ...]
              ) -> list[list[float]]:
    """Per table column the products ``share x column value`` of every cell."""
    if len(cells) > NUMPY_FROM_CELLS:
        prods: list[list[float]] = (np.array(shares)[:, None]
                                    * _moment_table(shape)[cells]).T.tolist()
        return prods
    centres, squares = _axis_centres(shape)
    dims = len(shape)
    coords: list[list[int]] = [[] for _ in shape]
    for cell in cells:   # C order: the last axis varies fastest
        for a in range(dims - 1, 0, -1):
            cell, c = divmod(cell, shape[a])
            coords[a].append(c)
        coords[0].append(cell)
    return ([[v * col[c] for v, c in zip(shares, cs)] for col, cs in zip(centres, coords)]
            + [[v * col[c] for v, c in zip(shares, cs)] for col, cs in zip(squares, coords)])


def _log(v: float) -> float:
    return math.log(v) if v > 0 else (-math.inf if v == 0 else math.nan)


def _sum(values: list[float]) -> float:
    """Return the exact sum rounded once; NaN for inf - inf, inf past float64 (as NumPy)."""
    try:
        return math.fsum(values)
    except ValueError:      # -inf + inf
        return math.nan
    except OverflowError:   # finite terms whose sum passes float64's range
        return float(np.sum(values))


_LOG_CENTRES: dict[int, tuple[list[float], float]] = {}


def _log_centres(gz: int) -> tuple[list[float], float]:
    """Per depth cell the log of its centre in (0, 1) of the axis; the log of NEAR_FACTOR."""
    table = _LOG_CENTRES.get(gz)
    if table is None:
        table = _LOG_CENTRES[gz] = ([math.log((c + 0.5) / gz) for c in range(gz)],
                                    math.log(NEAR_FACTOR))
    return table


def depth_stats(cells: list[int], shares: list[float], gz: int) -> list[float]:
    """Return the :data:`ROBUST_DEPTH` features of a 3D window's cells (depth the last axis).

    The depth marginal's cell totals are exact sums (``math.fsum``), added up in depth order,
    so the quantiles do not depend on the order of the cells. Log depth is of the cell
    centre as a share of the axis (``log(depth / depth_max)``; the trees split on it the same
    as on metres). NaN where the shares are not finite.
    """
    by: dict[int, list[float]] = {}
    for cell, v in zip(cells, shares):
        by.setdefault(cell % gz, []).append(v)
    zs = sorted(by)
    w = [_sum(by[z]) for z in zs]
    total = _sum(w)
    if not (total > 0 and math.isfinite(total)):
        return [math.nan] * len(ROBUST_DEPTH)
    logs, near = _log_centres(gz)
    quart: list[float] = []
    acc, k = 0.0, 0
    for q in (0.25, 0.5, 0.75):
        while k < len(zs) - 1 and acc + w[k] < q * total:
            acc += w[k]
            k += 1
        quart.append(logs[zs[k]])
    med = quart[1]
    inside = _sum([v for z, v in zip(zs, w) if abs(logs[z] - med) <= near])
    return [med, quart[2] - quart[0], inside / total]


def moment_list(idx: NDArray[np.integer] | list[int], val: NDArray[np.floating] | list[float],
                shape: tuple[int, ...], depth: str = 'moments') -> list[float]:
    """:func:`heatmap_moments` as a list: the arithmetic of both, training and predict.

    Every sum is exact (``math.fsum``: one rounding, in no particular order), so the result
    does not depend on how, or on which CPU, the products were formed.
    """
    dims = len(shape)
    robust = robust_depth(dims, depth)
    shares: list[float] = val.tolist() if isinstance(val, np.ndarray) else list(val)
    if not shares:
        return [0.0] * (2 * dims + 4 + (1 if robust else 0))
    cells: list[int] = idx.tolist() if isinstance(idx, np.ndarray) else list(idx)
    m = [_sum(col) for col in _products(cells, shares, shape)]
    mean = m[:dims]
    # Elementwise IEEE operations and a correctly rounded sqrt.
    sd = [math.sqrt(max(s2 - mu * mu, 0.0)) for s2, mu in zip(m[dims:], mean)]
    if robust:   # the cell statistics of the image plane: the same whatever the depth does
        return (mean[:2] + sd[:2] + _cell_stats(_plane_shares(cells, shares, shape[2]))
                + depth_stats(cells, shares, shape[2]))
    return mean + sd + _cell_stats(shares)


def _cell_stats(shares: list[float]) -> list[float]:
    """Occupied cells, peak share, concentration and entropy of the shares."""
    concentration = _sum([v * v for v in shares])
    peak = max(shares) if concentration == concentration else math.nan   # NaN: as NumPy's
    return [float(len(shares)), peak, concentration, -_sum([v * _log(v) for v in shares])]


def _plane_shares(cells: list[int], shares: list[float], gz: int) -> list[float]:
    """Return the x / y marginal of a 3D window: per occupied image cell its share total."""
    by: dict[int, list[float]] = {}
    for cell, v in zip(cells, shares):
        by.setdefault(cell // gz, []).append(v)
    return [_sum(by[c]) for c in sorted(by)]


def heatmap_moments(idx: NDArray[np.integer], val: ArrayLike, shape: tuple[int, ...],
                    out: FloatArray | None = None, depth: str = 'moments') -> FloatArray:
    """Summary features of one heatmap given by its non-zero cells.

    Per axis the mean and standard deviation of the cell centre (in [0, 1] of the axis),
    then the number of occupied cells, the largest cell share, the sum of squared shares
    (concentration) and the entropy: ``2 * dims + 4`` float64 values (written into the
    first ``2 * dims + 4`` entries of ``out`` if given, which is returned); with the
    ``robust`` depth summary, :func:`moment_names` says which.
    """
    row = moment_list(idx, np.asarray(val, np.float64), shape, depth)
    if out is None:
        return np.array(row, np.float64)
    out[:len(row)] = row
    return out


def window_summary(idx: NDArray[np.integer], val: NDArray[np.floating], shape: tuple[int, ...],
                   n_events: int = 0, depth: str = 'moments') -> FloatArray:
    """:func:`heatmap_moments` of the cells, then the ``n_events`` event columns (dense).

    ``idx`` sorted; entries at or past the cells (``prod(shape)``) are event columns.
    """
    if not n_events:
        return heatmap_moments(idx, val, shape, depth=depth)
    n_cells = math.prod(shape)
    n_mom = len(moment_names(len(shape), depth))
    split = int(np.searchsorted(idx, n_cells))
    out = np.zeros(n_mom + n_events)
    out[idx[split:] - (n_cells - n_mom)] = val[split:]
    return heatmap_moments(idx[:split], val[:split], shape, out, depth)


def moments_of(X: RowsIn, shape: tuple[int, ...], n_events: int = 0,
               depth: str = 'moments') -> FloatArray:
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
        out.append(window_summary(idx, val, shape, n_events, depth))
    return np.array(out).reshape(rows.shape[0], len(moment_names(len(shape), depth)) + n_events)
