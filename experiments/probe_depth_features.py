#!/usr/bin/env python3
"""Which depth features and training depth hold up on realistic depth: forests on summaries.

    .venv/bin/python experiments/probe_depth_features.py [--camera neon] [--recordings 4]
        [--minutes 2] [--train-models vergence vergence,constant ...]
    .venv/bin/python experiments/probe_depth_features.py --robust-events [--camera neon]

Simulated data of one camera: training walk (seed 0) + tabletop (seed 1), testing walk
(seed 900) + tabletop (seed 901), ``--recordings`` of ``--minutes`` each (test: half as
many recordings). T = 100, G = 20 (3D), events, protocol phases dropped, every 4th training
window, frame label, the shipped classifier's forest (``events_moments`` tuned: no saccade
size). The training depth is redrawn with each training depth model
(``learning.training.redraw_depth``), the test depth with each test model; per feature set
and training model the frame ROC AUC on each test scenario and depth. Feature sets: the
first bundles' depth moments (mean and sd of the depth cell), the robust depth features
(``core.predict.moments.ROBUST_DEPTH``, with the image-plane cell statistics), those without
the event columns' raw depth statistics (:data:`Z_EVENTS`), without the median too (only
how spread the depth is), no depth feature at all, and the robust ones without the window's
position (``mean_x``, ``mean_y``). Every figure is from SIMULATED data.

``--robust-events``: instead, the event columns' robust depth statistics
(``EventConfig.depth_stats='robust'``, ``core.event_depth``) on the shipped recipe's
training depth (``vergence,constant,lognormal:0.3``; the summary's depth moments): (a) the
current recipe (raw columns), (b) the robust columns added, (c) the robust columns in place
of ``z_sd`` / ``z_range``; per test scenario and depth the frame ROC AUC, balanced accuracy
and accuracy at score 0.5, and the majority baseline.
"""

from __future__ import annotations

import argparse
import dataclasses

from _probes import summary_classifier
from gaze_object_detector.core.event_depth import ROBUST_NAMES
from gaze_object_detector.core.events import event_names, EventConfig
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows, LabelledWindows
from gaze_object_detector.core.predict.moments import moment_names, moments_of
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.methods.moments import SACCADE_SIZE
from gaze_object_detector.learning.training import redraw_depth
import numpy as np
from sklearn.metrics import balanced_accuracy_score, roc_auc_score

TRAIN_MODELS = ['clean', 'vergence', 'vergence,constant', 'vergence,lognormal:0.3',
                'vergence,constant,lognormal:0.3']
TEST_MODELS = ['clean', 'lognormal:0.16', 'vergence', 'lognormal:0.5', 'constant']
#: The event columns' raw depth statistics (of the exact samples, ``core.events``).
Z_EVENTS = ['z_last', 'z_mean', 'z_sd', 'z_range']
SETS = {'depth moments': ('moments', []),
        'robust depth': ('robust', []),
        'robust, no z events': ('robust', Z_EVENTS),
        'robust, no median, no z events': ('robust', ['median_log_z'] + Z_EVENTS),
        'no depth feature': ('robust', ['median_log_z', 'iqr_log_z', 'near_median_z']
                             + Z_EVENTS),
        'robust, no position': ('robust', ['mean_x', 'mean_y'])}
#: --robust-events: the feature sets (columns left out of the robust event set).
ROBUST_SETS = {'(a) current': list(ROBUST_NAMES), '(b) robust added': [],
               '(c) robust for sd/range': ['z_sd', 'z_range']}
ROBUST_TEST = ['vergence', 'lognormal:0.16', 'lognormal:0.3', 'lognormal:0.5', 'constant']


def windows(recs: list, cfg: FeatureConfig, stride: int) -> LabelledWindows:
    """Every ``stride``-th window of the recordings outside the protocol phases."""
    win = labelled_windows(recs, cfg, 'drop')
    return win.take(slice(None, None, stride)) if stride > 1 else win


def main() -> None:
    """Print one line per feature set and training depth."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--camera', default='neon')
    ap.add_argument('--recordings', type=int, default=4)
    ap.add_argument('--minutes', type=float, default=2.0)
    ap.add_argument('--train-models', nargs='+', default=TRAIN_MODELS, metavar='NAME[,NAME]')
    ap.add_argument('--robust-events', action='store_true',
                    help="compare the event columns' robust depth statistics instead")
    a = ap.parse_args()
    n_test = max(a.recordings // 2, 1)
    train = {sc: simulate_recordings(a.recordings, a.minutes, min(a.recordings, 5), seed,
                                     camera=a.camera, scenario=sc, depth_model='clean')
             for sc, seed in (('walk', 0), ('tabletop', 1))}
    test = {sc: simulate_recordings(n_test, a.minutes, n_test, seed, camera=a.camera,
                                    scenario=sc, depth_model='clean')
            for sc, seed in (('walk', 900), ('tabletop', 901))}
    w, h = train['walk'][0].width, train['walk'][0].height
    if a.robust_events:
        robust_events(a.camera, train, test, w, h)
        return
    cfg = FeatureConfig(dims=3, grid=20, window=100, width=w, height=h,
                        events=EventConfig.for_camera(w, h))
    test_win = {(sc, m): windows(redraw_depth(recs, [m], 7), cfg, 1)
                for sc, recs in test.items() for m in TEST_MODELS}
    print(f'{a.camera}: frame ROC AUC on new seeds (test scenario/depth), SIMULATED data')
    for train_model in a.train_models:
        recs = train['walk'] + train['tabletop']
        win = windows(redraw_depth(recs, train_model.split(','), 0), cfg, 4)
        for label, (depth, drop) in SETS.items():
            names = moment_names(3, depth) + event_names(3)
            cols = [i for i, n in enumerate(names) if n not in set(drop) | set(SACCADE_SIZE)]
            x = moments_of(win.X, cfg.shape, cfg.n_events, depth)[:, cols]
            forest = summary_classifier().fit(x, win.frame_label)
            cells = []
            for (sc, m), tw in test_win.items():
                xt = moments_of(tw.X, cfg.shape, cfg.n_events, depth)[:, cols]
                auc = roc_auc_score(tw.frame_label, forest.predict_proba(xt)[:, 1])
                cells.append(f'{sc[0]}/{m.replace("lognormal:", "ln")} {auc:.3f}')
            print(f'train {train_model:22s} {label:30s} ' + ' '.join(cells), flush=True)


def robust_events(camera: str, train: dict, test: dict, w: int, h: int) -> None:
    """Print per feature set the figures of :data:`ROBUST_SETS` on each test depth."""
    cfg = FeatureConfig(dims=3, grid=20, window=100, width=w, height=h,
                        events=dataclasses.replace(EventConfig.for_camera(w, h),
                                                   depth_stats='robust'))
    test_win = {(sc, m): windows(redraw_depth(recs, [m], 7), cfg, 1)
                for sc, recs in test.items() for m in ROBUST_TEST}
    recs = train['walk'] + train['tabletop']
    win = windows(redraw_depth(recs, ['vergence', 'constant', 'lognormal:0.3'], 0), cfg, 4)
    names = moment_names(3, 'moments') + event_names(3, 'robust')
    print(f'{camera}: train vergence,constant,lognormal:0.3; frame ROC AUC / balanced '
          'accuracy / accuracy at 0.5 (majority baseline) on new seeds, SIMULATED data')
    for label, drop in ROBUST_SETS.items():
        cols = [i for i, n in enumerate(names) if n not in set(drop) | set(SACCADE_SIZE)]
        x = moments_of(win.X, cfg.shape, cfg.n_events, 'moments')[:, cols]
        forest = summary_classifier().fit(x, win.frame_label)
        for (sc, m), tw in test_win.items():
            xt = moments_of(tw.X, cfg.shape, cfg.n_events, 'moments')[:, cols]
            score = forest.predict_proba(xt)[:, 1]
            y = np.asarray(tw.frame_label)
            flag = score >= 0.5
            print(f'{label:24s} {sc:8s} {m:15s} AUC {roc_auc_score(y, score):.3f} '
                  f'bal {balanced_accuracy_score(y, flag):.3f} acc {np.mean(flag == y):.3f} '
                  f'(majority {max(y.mean(), 1 - y.mean()):.3f})', flush=True)


if __name__ == '__main__':
    main()
