"""The package's own scikit-learn estimators: MATLAB's defaults where scikit-learn differs.

:class:`HeatmapMoments` (heatmap rows to summary features), :class:`MatlabSVR` (``fitrsvm``'s
box constraint and epsilon rule), :class:`SubsetGPR` (``fitrgp``'s subset-of-data active set)
and the :class:`RowSpaceEmbedding` it uses for wide inputs. No ROS.
"""

from __future__ import annotations

from typing import Any

from gaze_object_detector.core.predict.base import RowsIn
from gaze_object_detector.core.predict.moments import moments_of
from gaze_object_detector.core.sparse import SparseLike
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.sparse as sp
from sklearn.base import BaseEstimator, RegressorMixin, TransformerMixin


def _iqr(y: np.ndarray) -> float:
    q75, q25 = np.percentile(y, [75, 25])
    return float(q75 - q25)


class HeatmapMoments(TransformerMixin, BaseEstimator):
    """Window rows to summary features (``core.predict.moments.window_summary``).

    Per-axis mean and spread of the gaze cells, occupied cells, peak share, concentration
    and entropy, then the ``n_events`` eye-movement event columns; ``columns`` (None: all)
    picks which of them the model sees; ``depth`` is the depth summary
    (``core.predict.moments.DEPTH_SUMMARIES``).
    """

    def __init__(self, shape: tuple[int, ...] = (10, 10, 10), n_events: int = 0,
                 columns: tuple[int, ...] | None = None, depth: str = 'moments') -> None:
        """Store the grid shape (``FeatureConfig.shape``), event columns and selection."""
        self.shape = shape
        self.n_events = n_events
        self.columns = columns
        self.depth = depth

    def __sklearn_tags__(self) -> Any:
        """Tags: learns nothing (each row is summarised alone), so it needs no fit."""
        tags = super().__sklearn_tags__()
        tags.requires_fit = False
        return tags

    def fit(self, X: RowsIn, y: ArrayLike | None = None) -> HeatmapMoments:
        """Nothing to learn."""
        return self

    def transform(self, X: RowsIn) -> NDArray[np.float64]:
        """Summary features, ``(n, 2 * dims + 4 + n_events)`` or the chosen columns."""
        out = moments_of(X, tuple(self.shape), self.n_events, self.depth)
        return out if self.columns is None else out[:, list(self.columns)]


class MatlabSVR(RegressorMixin, BaseEstimator):
    """``fitrsvm`` defaults on top of scikit-learn's SVR (one output).

    MATLAB sets ``BoxConstraint = iqr(y) / 1.349`` and ``Epsilon = iqr(y) / 13.49`` from
    the training targets; ``fit`` computes them and fits ``sklearn.svm.SVR`` (``svr_``).
    """

    def __init__(self, gamma: float = 1.0, C_scale: float = 1.0, random_state: int = 0) -> None:
        """Store hyper-parameters (scikit-learn style)."""
        self.gamma = gamma
        self.C_scale = C_scale
        self.random_state = random_state

    def fit(self, X: SparseLike | ArrayLike, y: ArrayLike) -> MatlabSVR:
        """Fit SVR with MATLAB's box constraint and epsilon rule."""
        from sklearn.svm import SVR

        y = np.asarray(y, dtype=np.float64).ravel()
        iqr = _iqr(y) or float(np.std(y)) or 1.0
        self.svr_ = SVR(kernel='rbf', gamma=self.gamma, C=self.C_scale * iqr / 1.349,
                        epsilon=iqr / 13.49, cache_size=500)
        self.svr_.fit(X, y)
        return self

    def predict(self, X: SparseLike | ArrayLike) -> NDArray[np.float64]:
        """Predicted values."""
        return self.svr_.predict(X)


class RowSpaceEmbedding:
    """Map rows to coordinates that keep every distance to the fitted rows exactly.

    Fitted on ``A`` (n x D, often sparse and wide), a row ``x`` maps to
    ``(x A^T Q L^-1/2, ||x_perp||)``: its projection onto the row space of ``A`` in an
    orthonormal basis plus the norm of the rest, so ``||e(x) - e(a_i)|| = ||x - a_i||``.
    This lets a Gaussian process on 2,000 rows of 125,000 cells run on <= 2,001 columns.
    """

    def fit(self, A: SparseLike | ArrayLike) -> RowSpaceEmbedding:
        """Fit on the rows of ``A``."""
        rows = sp.csr_matrix(A, dtype=np.float64)
        gram = (rows @ rows.T).toarray()
        evals, evecs = np.linalg.eigh(gram)
        keep = evals > evals.max() * 1e-10 if evals.size else np.zeros(0, bool)
        self.A_ = rows
        self.proj_ = evecs[:, keep] / np.sqrt(evals[keep])
        return self

    def transform(self, X: SparseLike | ArrayLike) -> NDArray[np.float64]:
        """Embedded rows (dense float64)."""
        mat = sp.csr_matrix(X, dtype=np.float64)
        inner = (mat @ self.A_.T).toarray()
        z = inner @ self.proj_
        sq = np.asarray(mat.multiply(mat).sum(axis=1)).ravel()
        rest = np.sqrt(np.maximum(sq - (z * z).sum(axis=1), 0.0))
        return np.hstack([z, rest[:, None]])


class SubsetGPR(RegressorMixin, BaseEstimator):
    """``fitrgp`` with MATLAB's subset-of-data active set and a squared-exponential kernel.

    Fits scikit-learn's ``GaussianProcessRegressor`` (``gpr_``) with kernel
    ``C * exp(-gamma ||a - b||^2) + noise`` on at most ``active_set_size`` random rows;
    ``normalize_y`` plays the part of MATLAB's constant basis. Initial values follow
    ``fitrgp``: length scale = mean of the feature standard deviations, signal and noise
    standard deviation = std(y) / sqrt(2). All outputs share one kernel (MATLAB fits one
    model per output). Wide inputs go through :class:`RowSpaceEmbedding` first.
    """

    def __init__(self, active_set_size: int = 2000, random_state: int = 0,
                 optimize: bool = True) -> None:
        """Store hyper-parameters (scikit-learn style)."""
        self.active_set_size = active_set_size
        self.random_state = random_state
        self.optimize = optimize

    def fit(self, X: SparseLike | ArrayLike, y: ArrayLike) -> SubsetGPR:
        """Fit on a random active set of the rows."""
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, PairwiseKernel, WhiteKernel

        mat = sp.csr_matrix(X, dtype=np.float64)
        target = np.asarray(y, dtype=np.float64)
        n = mat.shape[0]
        rng = np.random.default_rng(self.random_state)
        rows = np.sort(rng.choice(n, self.active_set_size, replace=False)) \
            if n > self.active_set_size else np.arange(n)
        Xa, ya = mat[rows], target[rows]
        mean = np.asarray(Xa.mean(axis=0)).ravel()
        var = np.asarray(Xa.multiply(Xa).mean(axis=0)).ravel() - mean ** 2
        sigma_l = float(np.mean(np.sqrt(np.maximum(var, 0.0)))) or 1.0
        gamma0 = 1.0 / (2.0 * sigma_l ** 2)
        kernel = (ConstantKernel(0.5, (1e-3, 1e3))
                  * PairwiseKernel(gamma=gamma0, gamma_bounds=(gamma0 * 1e-4, gamma0 * 1e4),
                                   metric='rbf')
                  + WhiteKernel(0.5, (1e-5, 1e1)))
        self.embed_ = RowSpaceEmbedding().fit(Xa) if Xa.shape[1] > Xa.shape[0] else None
        Z = self.embed_.transform(Xa) if self.embed_ is not None else Xa.toarray()
        self.gpr_ = GaussianProcessRegressor(
            kernel=kernel, normalize_y=True, random_state=self.random_state,
            optimizer='fmin_l_bfgs_b' if self.optimize else None)
        self.gpr_.fit(Z, ya)
        self.X_active_ = Xa
        return self

    def predict(self, X: SparseLike | ArrayLike) -> NDArray[np.float64]:
        """Posterior mean."""
        if self.embed_ is not None:
            return self.gpr_.predict(self.embed_.transform(X))
        return self.gpr_.predict(sp.csr_matrix(X).toarray())
