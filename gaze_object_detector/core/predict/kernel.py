"""Lean RBF kernel expansions: SVM and Gaussian-process mean.

SVM support vectors and dual coefficients, or the Gaussian process's active set and
``alpha_``, with an optional per-cell scale (the SVM's standardisation):
``y_scale * (constant * sum_i coef_i exp(-gamma ||x - p_i||^2) + intercept) + y_offset``.
NumPy only.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import (as_rows, batch_rows, BatchOut, FloatArray,
                                                    join_batches, LeanModel, OneOut, Rows,
                                                    RowsIn, stored_rows)
from gaze_object_detector.core.sparse import Csr
import numpy as np
from numpy.typing import NDArray


class LeanKernel(LeanModel):
    """RBF kernel expansion: SVM (classification or per-output regression) or GP mean."""

    KIND = 'kernel'

    def __init__(self, arrays: dict[str, NDArray[np.generic]], meta: dict[str, Any],
                 n_features: int) -> None:
        """Build from exported arrays."""
        super().__init__(arrays, meta, n_features)
        a = arrays
        self.flavour = str(self.params.get('flavour', ''))
        self.rows = Rows(stored_rows(a, 'P_', n_features))
        self.coef = np.asarray(a['coef'], np.float64).reshape(self.rows.n, -1)
        self.n_out = self.coef.shape[1]
        self.gamma, self.constant, self.intercept, self.y_scale, self.y_offset = (
            np.asarray(a[name], np.float64).reshape(self.n_out)
            for name in ('gamma', 'constant', 'intercept', 'y_scale', 'y_offset'))
        self.scale = np.asarray(a['scale'], np.float64) if 'scale' in a else None
        if self.scale is not None and self.scale.shape != (n_features,):
            raise ValueError(f'scale has shape {self.scale.shape}, expected ({n_features},)')
        self.one_gamma = bool(np.all(self.gamma == self.gamma[0]))
        self.nbytes = self.rows.nbytes + self.coef.nbytes + (
            self.scale.nbytes if self.scale is not None else 0)

    def _expand(self, d2: FloatArray) -> FloatArray:
        s: FloatArray
        if self.one_gamma:
            s = np.exp(-self.gamma[0] * d2) @ self.coef
        else:
            s = np.stack([np.exp(-g * d2) @ self.coef[:, j] for j, g in enumerate(self.gamma)],
                         axis=-1)
        out: FloatArray = self.y_scale * (self.constant * s + self.intercept) + self.y_offset
        return out

    def _finish(self, out: FloatArray) -> BatchOut:
        if self.classifier:
            dec = out[..., 0]
            return 1.0 / (1.0 + np.exp(-dec)), dec > 0
        return out

    def predict_sparse(self, idx: NDArray[np.intp], val: FloatArray) -> OneOut:
        """One window given by its non-zero cells."""
        if self.scale is not None:
            val = val * self.scale[idx]
        out = self._finish(self._expand(self.rows.sqdist_sparse(idx, val)))
        return (float(out[0]), bool(out[1])) if isinstance(out, tuple) else out

    def predict_batch(self, X: RowsIn) -> BatchOut:
        """Many windows (dense or CSR)."""
        rows = as_rows(X)
        if self.scale is not None:
            rows = rows.scale_columns(self.scale) if isinstance(rows, Csr) else rows * self.scale
        chunk = max(1, 4_000_000 // max(self.rows.n, 1))
        parts = [self._finish(self._expand(self.rows.sqdist_batch(block)))
                 for _s, block in batch_rows(rows, chunk)]
        return join_batches(parts, self.classifier, self.n_out)

    def summary(self) -> str:
        """Short description."""
        return f'kernel {self.flavour}: {self.rows.n} prototypes, gamma {self.gamma[0]:.4g}'
