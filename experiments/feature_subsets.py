"""Which heatmap summary features transfer between scenarios (docs/results.md, section 6).

    .venv/bin/python experiments/feature_subsets.py DATA/walk_pupil-invisible \
        DATA/tabletop_pupil-invisible [--stride 16]

Builds the 3D G=20 T=100 windows of both datasets (protocol phases dropped, every
``stride``-th window), reduces them to the ``moments`` features (``core.predict.moments``)
and fits the shipped forest (20 trees, depth <= 10, min. leaf 20) on subsets of them and
on either label, then a few other forests on all of them. Prints the frame-level ROC AUC of
both scenario shifts and of 5-fold CV with recordings held out within each scenario. A
diagnostic of the features, not a tuning run: nothing here feeds a shipped bundle.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.metrics import roc_auc
from gaze_object_detector.core.predict.moments import moment_names, moments_of
from gaze_object_detector.learning.cv import folds, read_recordings
import numpy as np

SUBSETS = {
    'all ten': moment_names(3),
    'no mean position or depth': ['sd_x', 'sd_y', 'sd_z', 'cells', 'peak', 'concentration',
                                  'entropy'],
    'no means, depth spread / depth': ['sd_x', 'sd_y', 'rel_sd_z', 'cells', 'peak',
                                       'concentration', 'entropy'],
    'image spread and shape only': ['sd_x', 'sd_y', 'cells', 'peak', 'concentration',
                                    'entropy'],
    'no depth': ['mean_x', 'mean_y', 'sd_x', 'sd_y', 'cells', 'peak', 'concentration',
                 'entropy'],
}


def forest(trees: int = 20, leaf: int = 20, depth: int | None = 10) -> Any:
    """Return a random forest classifier (the shipped one by default)."""
    from sklearn.ensemble import RandomForestClassifier

    return RandomForestClassifier(trees, min_samples_leaf=leaf, max_depth=depth,
                                  random_state=0, n_jobs=1)


def frame_aucs(X: np.ndarray, target: np.ndarray, frame: np.ndarray, rec: np.ndarray,
               scen: np.ndarray, make: Any) -> list[float]:
    """Frame AUC of walk -> tabletop, tabletop -> walk, and within walk, within tabletop."""
    out = []
    for a, b in (('walk', 'tabletop'), ('tabletop', 'walk')):
        tr, te = scen == a, scen == b
        out.append(roc_auc(frame[te], make().fit(X[tr], target[tr]).predict_proba(X[te])[:, 1]))
    for s in ('walk', 'tabletop'):
        rows = np.flatnonzero(scen == s)
        score = np.zeros(len(rows))
        for tr, te in folds(len(rows), rec[rows], 'recording', 5):
            model = make().fit(X[rows[tr]], target[rows[tr]])
            score[te] = model.predict_proba(X[rows[te]])[:, 1]
        out.append(roc_auc(frame[rows], score))
    return out


def per_recording_z(X: np.ndarray, recording: np.ndarray) -> np.ndarray:
    """Standardise each feature within each recording (an unsupervised, per-wearer shift)."""
    out = np.empty_like(X)
    for rid in np.unique(recording):
        rows = recording == rid
        out[rows] = (X[rows] - X[rows].mean(axis=0)) / (X[rows].std(axis=0) + 1e-9)
    return out


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('walk', type=Path)
    ap.add_argument('tabletop', type=Path)
    ap.add_argument('--stride', type=int, default=16)
    args = ap.parse_args()
    recs = read_recordings([args.walk, args.tabletop])
    config = FeatureConfig(dims=3, grid=20, window=100, width=recs[0].width,
                           height=recs[0].height)
    win = labelled_windows(recs, config).take(slice(None, None, args.stride))
    feats = dict(zip(moment_names(3), moments_of(win.X, config.shape).T))
    feats['rel_sd_z'] = feats['sd_z'] / np.maximum(feats['mean_z'], 1e-3)
    print(f'{len(win)} windows (every {args.stride}th); frame-level ROC AUC\n')
    print('| features | label | forest | walk -> tabletop | tabletop -> walk | walk, held out '
          '| tabletop, held out |\n|---|---|---|---:|---:|---:|---:|')
    runs = [(name, label, 'shipped', forest) for name in SUBSETS for label in ('window', 'frame')]
    runs += [('all ten', 'frame', '100 trees, leaf 5', lambda: forest(100, 5, None)),
             ('all ten', 'frame', '100 trees, leaf 50', lambda: forest(100, 50, None)),
             ('per-recording z-scores of all ten', 'frame', 'shipped', forest),
             ('all ten and their per-recording z-scores', 'frame', 'shipped', forest)]
    base = np.column_stack([feats[c] for c in SUBSETS['all ten']])
    z = per_recording_z(base, win.recording)
    for name, label, desc, make in runs:
        X = (z if name.startswith('per-recording') else np.hstack([base, z])
             if name.startswith('all ten and') else
             np.column_stack([feats[c] for c in SUBSETS[name]]))
        aucs = frame_aucs(X, win.target(label), win.frame_label, win.recording, win.scenario,
                          make)
        print(f'| {name} | {label} | {desc} | ' + ' | '.join(f'{a:.3f}' for a in aucs) + ' |',
              flush=True)


if __name__ == '__main__':
    main()
