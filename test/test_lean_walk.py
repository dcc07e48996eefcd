"""The per-sample path's plain-Python parts give the bits of the NumPy ones they replace.

The node's window summary and tree walks avoid NumPy calls (each costs tens of us when it
runs cold, as at 200 Hz): the trees compare integer order keys instead of floats
(``forest.order_keys``), the moments sum exactly (``math.fsum``) with the products formed
in Python or NumPy, and the heatmap hands its shares over as lists (``shares()``).
"""

from __future__ import annotations

from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
from gaze_object_detector.core.predict import moments
from gaze_object_detector.core.predict.forest import _threshold_keys, order_keys
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

SPECIAL = [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, -np.nan, 1e-45, -1e-45, 1e-40,
           3.4028234663852886e38, -3.4028234663852886e38, 0.1, 0.30000001192092896]


def _float32_greater(x: float, t: float) -> bool:
    """Compare as scikit-learn's trees do: the feature cast to float32, then in float64."""
    with np.errstate(over='ignore'):
        return bool(np.float64(np.float32(x)) > t)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(SPECIAL),
                min_size=1, max_size=8),
       st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64)
                | st.sampled_from([v for v in SPECIAL if v == v and abs(v) < np.inf]),
                min_size=1, max_size=8))
def test_order_keys_compare_as_float32_features_against_float64_thresholds(xs, ts) -> None:
    # float32 neighbours of every threshold too: the cases where rounding decides
    ts = ts + [float(np.nextafter(np.float32(t), np.float32(d))) for t in ts
               for d in (-np.inf, np.inf) if abs(t) < 3e38]
    keys = order_keys(xs)
    thresholds = _threshold_keys(np.array(ts, np.float64)).tolist()
    for x, k in zip(xs, keys):
        for t, kt in zip(ts, thresholds):
            assert (k > kt) == _float32_greater(x, t), (x, t)


def test_order_keys_of_values_past_float32_are_infinite() -> None:
    assert order_keys([1e39, -1e39]) == order_keys([np.inf, -np.inf])


def _windows(seed: int, n: int, shape: tuple[int, ...]):
    rng = np.random.default_rng(seed)
    n_cells = int(np.prod(shape))
    for _ in range(n):
        k = int(rng.integers(1, 80))
        idx = np.sort(rng.choice(n_cells, size=k, replace=False))
        counts = rng.integers(1, 20, size=k)
        yield idx, (counts / counts.sum()).astype(np.float32)


@pytest.mark.parametrize('shape', [(30, 30), (20, 20, 20), (7, 5, 3)])
def test_moments_are_the_same_bits_with_products_in_python_or_numpy(monkeypatch,
                                                                    shape) -> None:
    for idx, val in _windows(0, 150, shape):
        monkeypatch.setattr(moments, 'NUMPY_FROM_CELLS', 10**9)
        python = moments.moment_list(idx.tolist(), val.tolist(), shape)
        monkeypatch.setattr(moments, 'NUMPY_FROM_CELLS', 0)
        vectorised = moments.moment_list(idx, val.astype(np.float64), shape)
        assert python == vectorised
        # and the moments they stand for, by NumPy's own (order-dependent) sums
        v = val.astype(np.float64)
        table = moments._moment_table(shape)[idx]
        m = v @ table
        dims = len(shape)
        ref = np.r_[m[:dims], np.sqrt(np.maximum(m[dims:] - m[:dims] ** 2, 0)),
                    len(v), v.max(), v @ v, -(v @ np.log(v))]
        np.testing.assert_allclose(python, ref, rtol=1e-12, atol=1e-15)


def test_moments_of_odd_shares_follow_numpy() -> None:
    shape = (4, 4)
    nan = moments.moment_list([0, 5], [np.nan, 0.5], shape)
    assert np.isnan(nan[5]) and np.isnan(nan[6])   # peak and concentration
    huge = moments.moment_list([0, 5], [np.inf, -np.inf], shape)
    assert np.isnan(huge[0])   # inf - inf, not an error
    assert moments.moment_list([], [], shape) == [0.0] * 8


@pytest.mark.parametrize('window_s', [None, 0.2])
def test_heatmap_shares_are_its_sparse_cells(window_s) -> None:
    config = FeatureConfig(dims=3, grid=8, window=40, window_s=window_s)
    heatmap = SlidingHeatmap(config)
    rng = np.random.default_rng(3)
    assert heatmap.shares() == ([], [])
    for i in range(400):
        heatmap.push(i * 5_000_000, *(rng.random(3) * [1088, 1080, 10.0]))
        idx, val = heatmap.sparse()
        cells, shares = heatmap.shares()
        assert cells == idx.tolist() and shares == val.tolist()


@pytest.mark.parametrize('shape', [(20, 20, 20), (7, 5, 3)])
def test_robust_depth_moments_same_bits_both_ways_and_as_numpy(monkeypatch, shape) -> None:
    names = moments.moment_names(3, 'robust')
    gz = shape[2]
    centres = np.log((np.arange(gz) + 0.5) / gz)
    for idx, val in _windows(1, 150, shape):
        monkeypatch.setattr(moments, 'NUMPY_FROM_CELLS', 10**9)
        python = moments.moment_list(idx.tolist(), val.tolist(), shape, 'robust')
        monkeypatch.setattr(moments, 'NUMPY_FROM_CELLS', 0)
        vectorised = moments.moment_list(idx, val.astype(np.float64), shape, 'robust')
        assert python == vectorised
        assert python == moments.moment_list(idx[::-1].tolist(), val[::-1].tolist(), shape,
                                             'robust')   # no dependence on the cell order
        got = dict(zip(names, python))
        v = val.astype(np.float64)
        z = idx % gz
        marginal = np.bincount(z, v, gz)
        cum = np.cumsum(marginal) / marginal.sum()
        q = [centres[np.searchsorted(cum, p - 1e-12)] for p in (0.25, 0.5, 0.75)]
        assert got['median_log_z'] == pytest.approx(q[1], abs=1e-12)
        assert got['iqr_log_z'] == pytest.approx(q[2] - q[0], abs=1e-12)
        near = np.abs(centres - q[1]) <= np.log(moments.NEAR_FACTOR) + 1e-12
        assert got['near_median_z'] == pytest.approx(marginal[near].sum() / v.sum(), abs=1e-9)
        plane = np.bincount(idx // gz, v)
        plane = plane[plane > 0]
        assert got['cells'] == len(plane)
        assert got['entropy'] == pytest.approx(-(plane @ np.log(plane)), abs=1e-9)
        xy = moments.moment_list(idx, v, shape)
        assert python[:4] == xy[:2] + xy[3:5]   # x / y moments as in the first summary


def test_robust_depth_of_a_constant_depth_window_is_its_plane() -> None:
    """All samples in one depth cell: no spread, all near; the plane's cell statistics."""
    shape = (6, 6, 4)
    cells, shares = [0 * 4 + 2, 7 * 4 + 2, 9 * 4 + 2], [0.5, 0.25, 0.25]
    got = dict(zip(moments.moment_names(3, 'robust'),
                   moments.moment_list(cells, shares, shape, 'robust')))
    assert got['iqr_log_z'] == 0.0 and got['near_median_z'] == 1.0
    assert got['median_log_z'] == pytest.approx(np.log(2.5 / 4))
    assert got['cells'] == 3 and got['peak'] == 0.5
    nan = moments.moment_list([0, 5], [np.nan, 0.5], shape, 'robust')
    assert np.isnan(nan[-3:]).all()
    assert moments.moment_list([], [], shape, 'robust') == [0.0] * 11
