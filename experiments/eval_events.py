"""Frame-level figures of the moments, events and events_moments classifiers (simulated data).

    .venv/bin/python experiments/eval_events.py --recordings 10 --minutes 2 --stride 3 \
        --out eval_events.json

Per camera (Pupil Invisible, Neon, Pupil Core) two simulated datasets, ``walk`` (seed 0)
and ``tabletop`` (seed 1), of ``--recordings`` x ``--minutes`` (5 subjects), windows of
T = 100 samples (3D grid 20, 2D grid 30, as the shipped bundles), calibration and
validation phases dropped, every ``--stride``-th window, the classifier learning the
newest frame's box flag (``--label frame``). Within a scenario: ``--folds``-fold CV with
whole recordings held out (figures are means over folds); across: trained on one whole
scenario, tested on the other. Per case: frame ROC AUC, majority baseline, and balanced
accuracy at ``score > share of positives in the training windows`` (a rule chosen without
the test data). Prints a Markdown table; ``--out`` keeps the figures as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

from gaze_object_detector.core.events import event_names, EventConfig
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.core.predict.moments import moment_names, moments_of
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.cv import folds
from gaze_object_detector.learning.methods import make_classifier
from gaze_object_detector.learning.operating import classifier_scores
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np

CAMERAS = ('pupil-invisible', 'neon', 'pupil-core')
METHODS = ('moments', 'events', 'events_moments')


PRESET = ['tuned']


def figures(method: str, train, test, config: FeatureConfig) -> dict[str, float]:
    """Fit on ``train`` windows, score ``test`` windows (frame label)."""
    est = make_classifier(method, PRESET[0], config.n_features, shape=config.shape)
    est.fit(to_scipy(train.X), train.frame_label)
    score = classifier_scores(est, to_scipy(test.X))
    prior = float(train.frame_label.mean())
    m = binary_metrics(test.frame_label, score > prior, score)
    return {k: m[k] for k in ('roc_auc', 'majority', 'balanced_accuracy')}


def feature_aucs(win: dict, config: FeatureConfig) -> None:
    """Print each summary feature's own frame AUC within each scenario."""
    from sklearn.metrics import roc_auc_score

    names = moment_names(config.dims) + event_names(config.dims)
    values = {sc: moments_of(w.X, config.shape, config.n_events) for sc, w in win.items()}
    print('| feature | ' + ' | '.join(f'AUC within {sc}' for sc in win) + ' |')
    print('|---|' + '---:|' * len(win))
    for j, name in enumerate(names):
        print(f'| {name} | ' + ' | '.join(
            f'{roc_auc_score(win[sc].frame_label, values[sc][:, j]):.3f}' for sc in win) + ' |')


def within(method: str, win, config: FeatureConfig, k: int) -> dict[str, float]:
    """Mean over by-recording folds."""
    rows = []
    for train, test in folds(len(win), win.recording, 'recording', k):
        rows.append(figures(method, win.take(train), win.take(test), config))
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


def main() -> None:
    """Run every case and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--recordings', type=int, default=10)
    p.add_argument('--minutes', type=float, default=2.0)
    p.add_argument('--stride', type=int, default=3)
    p.add_argument('--folds', type=int, default=5)
    p.add_argument('--cameras', nargs='+', default=list(CAMERAS))
    p.add_argument('--dims', nargs='+', type=int, default=[3, 2])
    p.add_argument('--methods', nargs='+', default=list(METHODS))
    p.add_argument('--events-window', type=int, default=0,
                   help='event features window in samples (0: the heatmap window)')
    p.add_argument('--idt-dispersion', type=float, default=None,
                   help='I-DT dispersion threshold (deg; default: the events default)')
    p.add_argument('--preset', default='tuned', choices=['paper', 'tuned'])
    p.add_argument('--feature-aucs', action='store_true',
                   help="print each feature's own AUC per scenario instead")
    p.add_argument('--out', default='')
    a = p.parse_args()
    PRESET[0] = a.preset
    results = []
    print('| camera | dims | method | case | frame AUC | majority | bal. acc. |')
    print('|---|---|---|---|---:|---:|---:|')
    for cam in a.cameras:
        data = {sc: simulate_recordings(a.recordings, a.minutes, 5, seed, scenario=sc,
                                        camera=cam)
                for sc, seed in (('walk', 0), ('tabletop', 1))}
        w, h = data['walk'][0].width, data['walk'][0].height
        for dims in a.dims:
            config = FeatureConfig(dims=dims, grid=20 if dims == 3 else 30, window=100,
                                   width=w, height=h, events=dataclasses.replace(
                                       EventConfig.for_camera(w, h), window=a.events_window,
                                       **({} if a.idt_dispersion is None else {
                                           'idt_dispersion_deg': a.idt_dispersion})))
            t0 = time.perf_counter()
            win = {sc: labelled_windows(recs, config, 'drop').take(slice(None, None, a.stride))
                   for sc, recs in data.items()}
            feat_s = time.perf_counter() - t0
            if a.feature_aucs:
                feature_aucs(win, config)
                continue
            for method in a.methods:
                cases = {f'within {sc}': within(method, win[sc], config, a.folds)
                         for sc in win}
                cases['walk -> tabletop'] = figures(method, win['walk'], win['tabletop'],
                                                    config)
                cases['tabletop -> walk'] = figures(method, win['tabletop'], win['walk'],
                                                    config)
                for case, f in cases.items():
                    results.append({'camera': cam, 'dims': dims, 'method': method,
                                    'case': case, **f, 'windows': {
                                        sc: len(v) for sc, v in win.items()},
                                    'featurize_s': feat_s})
                    print(f'| {cam} | {dims}D | {method} | {case} | {f["roc_auc"]:.3f} | '
                          f'{f["majority"]:.3f} | {f["balanced_accuracy"]:.3f} |', flush=True)
    if a.out:
        with open(a.out, 'w') as fh:
            json.dump({'args': vars(a), 'results': results}, fh, indent=1)


if __name__ == '__main__':
    main()
