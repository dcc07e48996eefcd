"""Which summary features read the probes right: forests on subsets, fixation and scan shares.

    .venv/bin/python experiments/probe_feature_sets.py 3     # or 2 (dims)

Simulated Pupil Invisible data, 5 walk (seed 0) + 5 tabletop (seed 1) recordings of 1.5 min,
T = 100, the shipped grid, protocol phases dropped, every 3rd window, frame label. Per
feature set: a forest of the ``moments`` parameters on the window summary without the named
features, its frame AUC across scenarios (trained on one, tested on the other, both ways)
and the share of the probe's (``data/simulate/probe.py``) fixation and scan evaluations
that read "object" at thresholds 0.3 and 0.4 (the shipped bundles' thresholds lie near 0.3).
"""

from __future__ import annotations

import dataclasses
import sys

from _probes import summary_classifier
from gaze_object_detector.core.bundle import Bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.events import event_names, EventConfig
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows, LabelledWindows
from gaze_object_detector.core.predict.moments import moment_names
from gaze_object_detector.data.simulate import probe
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.cv import folds
from gaze_object_detector.learning.estimators import HeatmapMoments
from gaze_object_detector.learning.methods import make_regressor, regression_rows
from gaze_object_detector.learning.methods.moments import export
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np
from sklearn.metrics import roc_auc_score
from sklearn.pipeline import Pipeline

SACCADE_SIZE = ['sacc_amp_mean', 'v_peak', 'v_mean', 'dispersion', 'path']


def shares(bundle: Bundle, probes: dict, threshold: float) -> list[float]:
    """Share of evaluations reading "object" for the fixation and the scan probe."""
    bundle.threshold = threshold
    out = []
    for kind in ('fixation', 'scan'):
        det, flags = OnlineDetector(bundle), []
        for i, (x, y, z) in enumerate(probes[kind].tolist()):
            d = det.push(10**9 + i * 5_000_000, x, y, z).detection
            if d is not None:
                flags.append(d.detected)
        out.append(round(float(np.mean(flags)), 2))
    return out


def main(dims: int) -> None:
    """Print one line per feature set."""
    recs = (simulate_recordings(5, 1.5, 5, 0, scenario='walk')
            + [dataclasses.replace(r, recording_id='t' + r.recording_id)
               for r in simulate_recordings(5, 1.5, 5, 1, scenario='tabletop')])
    w, h = recs[0].width, recs[0].height
    cfg = FeatureConfig(dims=dims, grid=20 if dims == 3 else 30, window=100, width=w,
                        height=h, events=EventConfig.for_camera(w, h))
    win = LabelledWindows.concat([labelled_windows([r], cfg, 'drop') for r in recs],
                                 cfg.n_features).take(slice(None, None, 3))
    X, y = to_scipy(win.X), win.frame_label
    names = moment_names(dims) + event_names(dims)
    scenario = np.array([r[0] for r in win.recording])   # 'r' walk, 't' tabletop
    reg = make_regressor('moments', 'tuned', cfg.n_features, shape=cfg.shape)
    rows = regression_rows(win.label, win.box)
    reg.fit(X[rows], win.box[rows])
    probes = {kind: probe.stream(kind, np.random.default_rng(probe.SEED), w, h)[1]
              for kind in probe.KINDS}
    sets = {'all': [], 'no saccade size': SACCADE_SIZE,
            'no saccade size, no mean position': SACCADE_SIZE + ['mean_x', 'mean_y'],
            'events only, no saccade size': moment_names(dims) + SACCADE_SIZE,
            'moments only': event_names(dims)}
    for label, drop in sets.items():
        cols = tuple(i for i, n in enumerate(names) if n not in drop)

        def make() -> Pipeline:
            return Pipeline([('moments', HeatmapMoments(cfg.shape, cfg.n_events, cols)),
                             ('tree', summary_classifier())])
        aucs = [roc_auc_score(y[te], make().fit(X[tr], y[tr]).predict_proba(X[te])[:, 1])
                for tr, te in folds(len(win), scenario, 'recording', 2)]
        bundle = Bundle(cfg, export(make().fit(X, y), cfg.n_features),
                        export(reg, cfg.n_features))
        print(f'{dims}D | {label} | across-scenario AUC {np.round(aucs, 3).tolist()} | '
              f'fixation, scan at 0.3: {shares(bundle, probes, 0.3)} | at 0.4: '
              f'{shares(bundle, probes, 0.4)}', flush=True)


if __name__ == '__main__':
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
