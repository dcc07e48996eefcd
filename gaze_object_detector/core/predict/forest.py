"""Lean averaged decision trees (bagged trees / random forest), classifier or regressor.

scikit-learn's tree arrays (children, feature, threshold, value) of all trees in one
pre-order node numbering. A heatmap is sparse and every threshold is >= 0, so a node can
only send a window right if its feature is one of the window's non-zero cells. A window's
right turns are found at once from a feature -> nodes index, and each tree is walked turn
by turn (not node by node): from a node, the path follows left children (consecutive ids
in pre-order) to the first right turn or the chain's leaf. ``moments`` forests first
reduce the window to a few summary features (:mod:`.moments`: heatmap moments, then any
eye-movement event columns) and walk the trees node by node, in plain Python over one
compact integer array (see :func:`order_keys`). NumPy and the standard library only.
"""

from __future__ import annotations

from array import array
from bisect import bisect_left
import struct
from typing import Any

from gaze_object_detector.core.predict.base import (as_rows, batch_rows, BatchOut, FloatArray,
                                                    gather, join_batches, LeanModel, Matrix,
                                                    OneOut, RowsIn)
from gaze_object_detector.core.predict.moments import (moment_list, moment_names,
                                                       moments_of, ROBUST_DEPTH)
from gaze_object_detector.core.sparse import Csr
import numpy as np
from numpy.typing import NDArray


_INF_BITS = 0x7F800000        # float32 +inf; larger positive bits are NaN
_NEG_NAN_BITS = -0x800000     # negative bits above this (sign set, magnitude > inf) are NaN
_NAN_KEY = -(1 << 40)         # NaN compares false, so it always goes left: below every key


def order_keys(x: list[float]) -> list[int]:
    """Integers ordered as the float32 values of ``x`` (NaN: below every threshold's key).

    The node-by-node walk compares integers: ``x > t`` for a float32 ``x`` and a float64
    threshold ``t`` is ``order_keys([x]) > key`` of the largest float32 at or below ``t``
    (no float32 lies between them), with -0.0 thresholds taken as +0.0. A value x is
    rounded to float32 first (as NumPy's cast, inf past its range); NaN never goes right,
    as in the float comparison.
    """
    n = len(x)
    try:
        bits = struct.unpack(f'{n}i', struct.pack(f'{n}f', *x))
    except OverflowError:   # finite past float32's range: inf, as NumPy's cast gives
        with np.errstate(over='ignore'):
            bits = tuple(np.array(x, np.float32).view(np.int32).tolist())
    return [b if 0 <= b <= _INF_BITS else (
        _NAN_KEY if b > _INF_BITS or b > _NEG_NAN_BITS else -b - 2147483649) for b in bits]


def _threshold_keys(threshold: NDArray[np.float64]) -> NDArray[np.int64]:
    """:func:`order_keys` of the largest float32 at or below each (finite) threshold."""
    with np.errstate(over='ignore'):
        t = threshold.astype(np.float32)
    above = t.astype(np.float64) > threshold
    t[above] = np.nextafter(t[above], np.float32(-np.inf))
    t[t == 0] = 0.0   # -0.0 -> +0.0
    bits = t.view(np.int32).astype(np.int64)
    return np.where(bits >= 0, bits, -bits - 2147483649)


class LeanForest(LeanModel):
    """Averaged decision trees (bagged trees / random forest), classifier or regressor.

    As in scikit-learn, features are rounded to float32 before the (float64) thresholds.
    """

    KIND = 'forest'

    def __init__(self, arrays: dict[str, NDArray[np.generic]], meta: dict[str, Any],
                 n_features: int) -> None:
        """Build from exported arrays (pre-order node numbering, leaves have feature -1)."""
        super().__init__(arrays, meta, n_features)
        a, params = arrays, self.params
        self.moments = params.get('features') == 'moments'
        self.depth = 'moments'
        if self.moments:  # the window summary: moments, then the event columns
            self.shape = tuple(int(v) for v in params['shape'])
            self.n_cells = int(np.prod(self.shape))
            self.n_events = n_features - self.n_cells
            if self.n_events < 0:
                raise ValueError(f'moments of shape {self.shape} but {n_features} cells')
            # Bundles from before the robust depth features have no ``depth_summary``.
            self.depth = str(params.get('depth_summary', 'moments'))
            n_features = len(moment_names(len(self.shape), self.depth)) + self.n_events
        self.left = a['left'].astype(np.intp)
        self.right = a['right'].astype(np.intp)
        self.feature = a['feature'].astype(np.intp)
        self.threshold = a['threshold'].astype(np.float64)
        self.value = a['value'].astype(np.float64)
        self.roots = a['roots'].astype(np.intp)
        tree_out = np.asarray(a['tree_outputs'], bool)
        n = len(self.left)
        internal = self.feature >= 0
        ids = np.arange(n)
        if not (len(self.right) == len(self.threshold) == len(self.value) == n) or not n:
            raise ValueError('tree arrays differ in length')
        if (self.feature >= n_features).any():
            raise ValueError(f'a split uses feature {int(self.feature.max())} of {n_features}')
        if (internal & ((self.left != ids + 1) | (self.right <= ids + 1)
                        | (self.right >= n))).any() or (self.left[~internal] != -1).any():
            raise ValueError('tree nodes are not in pre-order')
        self.n_trees = len(self.roots)
        self.n_out = self.value.shape[1]
        if tree_out.shape != (self.n_trees, self.n_out):
            raise ValueError('tree_outputs does not match the trees and outputs')
        self.counts = np.maximum(tree_out.sum(axis=0), 1).astype(np.float64)
        self.internal = internal
        leaves = np.flatnonzero(~internal)
        self.chain_end = leaves[np.searchsorted(leaves, ids)]
        by_feature = np.flatnonzero(internal)
        by_feature = by_feature[np.argsort(self.feature[by_feature], kind='stable')]
        self.f_nodes = by_feature
        self.f_thr = self.threshold[by_feature]
        self.f_ptr = np.searchsorted(self.feature[by_feature], np.arange(n_features + 1))
        neg = np.flatnonzero(internal & (self.threshold < 0))
        self.neg = neg if neg.size else None
        self._end = self.chain_end.tolist()
        self._right = self.right.tolist()
        self._roots = self.roots.tolist()
        self._walk = self._packed() if self.moments else None
        self.nbytes = int(sum(x.nbytes for x in (self.left, self.right, self.feature,
                                                 self.threshold, self.value)))

    def _packed(self) -> tuple[array[int], array[float], list[int]]:
        """Build the node-by-node walk's arrays: few cache lines per window, no NumPy call.

        At 200 Hz every window runs cold (the caches are others' between samples), so
        what counts is how many memory lines a walk touches. Node ``i`` is three C ints
        at ``3 i``: its feature (-1: leaf), its threshold's order key (a leaf: its first
        value's offset) and ``3 x`` its right child; the left child is the next node
        (pre-order), mostly on the same line. The leaves' values are one float64 array.
        """
        if 3 * len(self.left) >= 2**31 or self.value.size >= 2**31:
            raise ValueError('too many tree nodes for the packed walk')
        leaf = ~self.internal
        nodes = np.empty((len(self.left), 3), np.int64)
        nodes[:, 0] = np.where(leaf, -1, self.feature)
        nodes[:, 1] = np.where(leaf, (np.cumsum(leaf) - 1) * self.n_out,
                               _threshold_keys(self.threshold))
        nodes[:, 2] = np.where(leaf, 0, 3 * self.right)
        return (array('i', nodes.ravel().tolist()), array('d', self.value[leaf].ravel().tolist()),
                [3 * r for r in self._roots])

    def _leaves_sparse(self, idx: NDArray[np.intp], val: NDArray[np.floating]) -> list[int]:
        pos, lens = gather(self.f_ptr, idx)
        turns = np.sort(self.f_nodes[pos][np.repeat(val, lens) > self.f_thr[pos]])
        if self.neg is not None:
            static = self.neg[~np.isin(self.feature[self.neg], idx)]
            turns = np.union1d(turns, static)
        g = turns.tolist()
        n_g = len(g)
        end, right = self._end, self._right
        leaves = []
        for node in self._roots:
            while True:
                e = end[node]
                k = bisect_left(g, node)
                if k < n_g and g[k] <= e:
                    node = right[g[k]]
                else:
                    leaves.append(e)
                    break
        return leaves

    def _finish(self, total: FloatArray) -> BatchOut:
        if self.classifier:
            p = total / self.n_trees
            return p[..., 1], p[..., 1] > p[..., 0]
        out: FloatArray = total / self.counts
        return out

    def window_features(self, idx: NDArray[np.integer] | list[int],
                        val: NDArray[np.floating] | list[float],
                        events: list[float] | None) -> list[int]:
        """Return the :func:`order_keys` of one window's summary, for :meth:`predict_keys`.

        ``idx`` sorted, ``val`` their non-zero shares (float32, or as floats in a list);
        ``events`` dense, the ``n_events`` event columns (None or empty without). The same
        numbers as the batch path's :func:`.moments.moments_of` of the window's row.
        """
        if len(events or ()) != self.n_events:
            raise ValueError(f'{len(events or ())} event features, the forest reads '
                             f'{self.n_events}')
        row = moment_list(idx, val, self.shape, self.depth)
        return order_keys(row + events if events else row)

    def predict_keys(self, keys: list[int]) -> OneOut:
        """One window given by the :func:`order_keys` of its moment features."""
        assert self._walk is not None, 'predict_keys needs a moments forest'
        nodes, values, roots = self._walk
        leaves = []
        for node in roots:  # pre-order: the left child is the next node
            f = nodes[node]
            while f >= 0:
                if keys[f] > nodes[node + 1]:
                    node = nodes[node + 2]
                else:
                    node += 3
                f = nodes[node]
            leaves.append(nodes[node + 1])
        # Sequential sums in tree order, as scikit-learn (not sum(): 3.12 compensates).
        if self.n_out == 2:
            t0 = t1 = 0.0
            for k in leaves:
                t0 += values[k]
                t1 += values[k + 1]
            total = [t0, t1]
        elif self.n_out == 4:
            t0 = t1 = t2 = t3 = 0.0
            for k in leaves:
                t0 += values[k]
                t1 += values[k + 1]
                t2 += values[k + 2]
                t3 += values[k + 3]
            total = [t0, t1, t2, t3]
        else:
            total = [0.0] * self.n_out
            for j in range(self.n_out):
                for k in leaves:
                    total[j] += values[k + j]
        if self.classifier:
            p0, p1 = total[0] / self.n_trees, total[1] / self.n_trees
            return p1, p1 > p0
        box: FloatArray = np.array(total) / self.counts
        return box

    def predict_sparse(self, idx: NDArray[np.intp], val: FloatArray) -> OneOut:
        """One window given by its non-zero cells (sorted indices)."""
        if self.moments:   # the row split into its cells and its dense event columns
            if not val.all():   # (NaN counts as non-zero, as in ``val != 0``)
                keep = val != 0
                idx, val = idx[keep], val[keep]
            split = int(np.searchsorted(idx, self.n_cells))
            events = [0.0] * self.n_events
            for i, v in zip(idx[split:].tolist(), val[split:].tolist()):
                events[i - self.n_cells] = v
            return self.predict_keys(self.window_features(idx[:split], val[:split], events))
        leaves = self._leaves_sparse(idx, val.astype(np.float32))
        total = np.cumsum(self.value[leaves], axis=0)[-1]  # tree order, as scikit-learn
        out = self._finish(total)
        return (float(out[0]), bool(out[1])) if isinstance(out, tuple) else out

    def _leaves_batch(self, X: Matrix) -> NDArray[np.intp]:
        m = X.shape[0]
        sample = np.repeat(np.arange(m), self.n_trees)
        node = np.tile(self.roots, m)
        dense = None if isinstance(X, Csr) else X
        if isinstance(X, Csr):
            n_feat = X.shape[1]
            keys = np.repeat(np.arange(m, dtype=np.int64), np.diff(X.indptr)) * n_feat \
                + X.indices
            data = X.data
        active = np.flatnonzero(self.internal[node])
        while active.size:
            nodes = node[active]
            feat = self.feature[nodes]
            if dense is None:
                q = sample[active].astype(np.int64) * n_feat + feat
                pos = np.minimum(np.searchsorted(keys, q), max(len(keys) - 1, 0))
                xv = np.where(keys[pos] == q, data[pos], 0.0) if len(keys) else np.zeros(len(q))
            else:
                xv = dense[sample[active], feat]
            node[active] = np.where(xv > self.threshold[nodes], self.right[nodes],
                                    self.left[nodes])
            active = active[self.internal[node[active]]]
        return node.reshape(m, self.n_trees)

    def predict_batch(self, X: RowsIn) -> BatchOut:
        """Many windows (dense or CSR)."""
        # scikit-learn's trees compare float32 features with float64 thresholds.
        rows: Matrix
        if self.moments:
            rows = moments_of(X, self.shape, self.n_events, self.depth).astype(np.float32)
        else:
            rows = as_rows(X, np.float32)
        parts = []
        for _start, block in batch_rows(rows, 2048):
            leaves = self._leaves_batch(block)
            parts.append(self._finish(np.cumsum(self.value[leaves], axis=1)[:, -1]))
        return join_batches(parts, self.classifier, self.n_out)

    def summary(self) -> str:
        """Short description."""
        what = ' on heatmap moments' if self.moments else ''
        if self.moments and self.depth != 'moments':
            what += f' ({self.depth} depth: {", ".join(ROBUST_DEPTH)})'
        return f'forest{what}: {self.n_trees} trees, {len(self.left)} nodes'
