"""``bench models``: the paper's resource table, scikit-learn vs the lean predict.

Also times the shipped bundles online: one window as the node's ``OnlineDetector.evaluate``
takes it (the heatmap's cells and the event features, then ``Bundle.predict_window``).
"""

from __future__ import annotations

import math
from pathlib import Path
import time
from typing import Any

from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.predict import lean_model
from gaze_object_detector.learning.methods import (export_model, make_classifier,
                                                   make_regressor, regression_rows)
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np


#: The two cells of the paper's resource table quoted in its text (1000 predictions, s).
PAPER_SECONDS = {('svm', 2, 10): 0.9, ('svm', 3, 50): 4062.0}


def bench_models(classifiers: list[str], regressors: list[str], grids: list[int],
                 dims: list[int], n_predictions: int = 1000, seed: int = 0) -> str:
    """Time ``n_predictions`` single-window predictions, scikit-learn vs the lean predict.

    Models are trained on a small simulated dataset (3 recordings of 1 minute, seed
    ``seed``); the windows predicted are those of another simulated recording.
    """
    from gaze_object_detector.data.simulate.dataset import simulate_recordings

    recs = simulate_recordings(4, minutes=1.0, subjects=2, seed=seed)
    lines = [f'# bench models: {n_predictions} single predictions (batch size 1); trained on '
             f'simulated data (3 x 1 min, seed {seed})', '',
             '| role | method | dims | grid | cells | sklearn s | lean s | speed-up | paper s '
             'per 1000 | vs paper | model MB | input dense KB | input sparse KB |',
             '|' + '---|' * 13]
    for d in dims:
        for g in grids:
            config = FeatureConfig(dims=d, grid=g, window=300)
            win = labelled_windows(recs[:3], config)
            X, label, box = to_scipy(win.X), win.label, win.box
            test = labelled_windows(recs[3:], config)
            pick = np.linspace(0, len(test) - 1, n_predictions).astype(int)
            Xt = to_scipy(test.X.take(pick))
            for role, methods in (('classifier', classifiers), ('regressor', regressors)):
                for m in methods:
                    if role == 'classifier':
                        est = make_classifier(m, 'paper', config.n_cells).fit(X, label)
                    else:
                        rows = regression_rows(label, box)
                        est = make_regressor(m, 'paper', config.n_cells).fit(X[rows],
                                                                             box[rows])
                    lean = lean_model(export_model(est, config.n_cells), config.n_cells)
                    rows_i = [Xt[i] for i in range(len(pick))]
                    t0 = time.perf_counter()
                    for r in rows_i:
                        est.predict(r)
                    t_sk = time.perf_counter() - t0
                    sparse = [(r.indices.astype(np.intp), r.data.astype(np.float64))
                              for r in rows_i]
                    t0 = time.perf_counter()
                    for idx, val in sparse:
                        lean.predict_sparse(idx, val)
                    t_lean = time.perf_counter() - t0
                    paper = PAPER_SECONDS.get((m, d, g)) if role == 'classifier' else None
                    scaled = t_lean * 1000 / n_predictions
                    nnz = np.mean([len(s[0]) for s in sparse])
                    lines.append(
                        f'| {role} | {m} | {d}D | {g} | {config.n_cells} | {t_sk:.3f} | '
                        f'{t_lean:.4f} | {t_sk / t_lean:.0f}x | '
                        f'{"" if paper is None else paper} | '
                        f'{"" if paper is None else f"{paper / scaled:.0f}x"} | '
                        f'{lean.nbytes / 1e6:.2f} | {config.n_cells * 4 / 1e3:.1f} | '
                        f'{nnz * 12 / 1e3:.2f} |')
    lines += ['', 'speed-up = scikit-learn time / lean time, both measured in this run; '
              '"vs paper" compares the lean time scaled to 1000 predictions with the paper\'s '
              'MATLAB figure (different machine). Input sizes: dense float32 vector vs the '
              'sparse (index int64, value float32) pairs of a window.']
    return '\n'.join(lines)


def bench_bundle(path: Path | str, n_windows: int = 2000, seed: int = 0,
                 repeats: int = 5) -> str:
    """Time one window of a bundle online (:func:`bench_bundles` of one bundle)."""
    return bench_bundles([path], n_windows, seed, repeats)[0]


def bench_bundles(paths: list[Path | str] | list[Path], n_windows: int = 2000, seed: int = 0,
                  repeats: int = 5) -> list[str]:
    """Time one window of each bundle online, as ``OnlineDetector.evaluate`` runs it.

    The windows are those of a simulated recording fed sample by sample; the budget line
    compares with 0.1 ms per window (200 Hz leaves 5 ms per sample). Each timed loop
    (features, models) runs ``repeats`` times, the bundles' passes interleaved (pass 1 of
    every bundle, then pass 2, ...), and the fastest pass counts, wall clock and CPU time
    each: on a shared machine a single pass swings by 20 % or more, and interleaving gives
    every bundle the same quiet moments. One line per bundle.
    """
    timings = [_BundleTiming(p, n_windows, seed) for p in paths]
    for _ in range(max(1, repeats)):
        for timing in timings:
            timing.one_pass()
    return [timing.line(max(1, repeats)) for timing in timings]


def _always(flag: bool, score: float) -> bool:
    return True


class _BundleTiming:
    """The windows of one bundle and the fastest pass of its two timed loops so far."""

    def __init__(self, path: Path | str, n_windows: int, seed: int) -> None:
        from gaze_object_detector.core.bundle import load_bundle
        from gaze_object_detector.core.events import SlidingEvents
        from gaze_object_detector.core.heatmap import SlidingHeatmap
        from gaze_object_detector.data.simulate.dataset import simulate_recordings

        self.path, self.bundle = path, load_bundle(path)
        cfg = self.config = self.bundle.config
        rec = simulate_recordings(1, minutes=1.0, subjects=1, seed=seed)[0]
        hm = self.hm = SlidingHeatmap(cfg)
        ev = self.ev = None if cfg.events is None else SlidingEvents(
            cfg.events, cfg.window, cfg.window_s, cfg.dims == 3)
        self.windows: list[tuple[Any, Any, list[float] | None]] = []
        step = max(1, len(rec.gaze_t) // n_windows)
        t_push = 0.0
        for i, (t, (x, y, z)) in enumerate(zip(rec.gaze_t.tolist(), rec.gaze_xyz.tolist())):
            if hm.push(int(t), x, y, z) and ev is not None:
                t0 = time.perf_counter()
                ev.push(int(t), x, y, z)
                t_push += time.perf_counter() - t0
            if hm.full and i % step == 0:
                self.windows.append((*self._cells(), None if ev is None else ev.features()))
        self.t_push = t_push / len(rec.gaze_t)
        self.best = [math.inf] * 4   # features wall, CPU; models wall, CPU (s per window)

    def _cells(self) -> tuple[Any, Any]:
        """Return the window's cells as ``OnlineDetector.evaluate`` takes them."""
        return self.hm.shares() if self.bundle.reads_summary else self.hm.sparse()

    def _features(self) -> None:
        cells, ev = self._cells, self.ev
        for _ in self.windows:
            cells()
            if ev is not None:
                ev.features()

    def _models(self) -> None:
        predict = self.bundle.predict_window
        for idx, val, events in self.windows:   # the box too, as for a detected window
            predict(idx, val, events, None, _always)

    def one_pass(self) -> None:
        """Time each loop once; keep the fastest."""
        n = max(len(self.windows), 1)
        for k, loop in ((0, self._features), (2, self._models)):
            t0, c0 = time.perf_counter(), time.process_time()
            loop()
            self.best[k] = min(self.best[k], (time.perf_counter() - t0) / n)
            self.best[k + 1] = min(self.best[k + 1], (time.process_time() - c0) / n)

    def line(self, repeats: int) -> str:
        """Return the report line."""
        t_feat, c_feat, t_pred, c_pred = self.best
        total, cpu = (t_feat + t_pred) * 1e6, (c_feat + c_pred) * 1e6
        events = ('' if self.ev is None else "; plus the events' update per sample "
                  f'{self.t_push * 1e6:.1f} us (every sample, evaluated or not)')
        return (f'bundle {self.path}: {self.config.describe()}; {len(self.windows)} windows, '
                f'fastest of {repeats} interleaved passes: features (cells, events) '
                f'{t_feat * 1e6:.1f} us + classifier and regressor {t_pred * 1e6:.1f} us '
                f'= {total:.1f} us per window wall clock ({total / 100:.2f} x the 0.1 ms '
                f'budget), {cpu:.1f} us CPU time ({cpu / 100:.2f} x){events}')
