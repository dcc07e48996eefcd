"""Does the direction of gaze motion add to the window summary? Frame AUCs with and without.

    .venv/bin/python experiments/probe_motion_direction.py [--recordings 8] [--minutes 2]

A walker who keeps looking at a thing being passed follows it outwards from the scene
centre (the focus of expansion); looking ahead, gaze stays near the centre. The window
summary (heatmap moments and event features) has no direction of motion, so this probes
five per-window features of it, from the window's own gaze samples: the mean radial
speed (px/s, positive outwards), its share of the speed, the direction consistency
(|sum of velocities| / sum of speeds), the radial drift from the first to the last sample
(px/s) and the mean eccentricity (px). Simulated Pupil Invisible data, walk (seed 0) and
tabletop (seed 1), T = 100, the shipped grids, protocol phases dropped, every 3rd window,
frame label. Prints each feature's own AUC per scenario, then the frame AUC of a forest
with the shipped ``moments`` parameters on the summary alone and with the five added:
within a scenario (5 folds, recordings held out) and across (trained on one, tested on
the other).
"""

from __future__ import annotations

import argparse

from _probes import auc_cells, scenario_aucs, shipped_config, summary_classifier
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.predict.moments import moments_of
from gaze_object_detector.data.recording import Recording
from gaze_object_detector.data.simulate.dataset import simulate_recordings
import numpy as np
from sklearn.metrics import roc_auc_score

NAMES = ('radial_speed', 'radial_share', 'consistency', 'radial_drift', 'eccentricity')
STEP = 4   # velocity over 4 samples (20 ms at 200 Hz)


def direction_features(rec: Recording, t_first: np.ndarray, t_last: np.ndarray,
                       centre: tuple[float, float]) -> np.ndarray:
    """Return the five features (:data:`NAMES`) of each window ``[t_first, t_last]``."""
    ok = np.isfinite(rec.gaze_xyz[:, :2]).all(axis=1)
    t, xy = rec.gaze_t[ok].astype(np.int64), rec.gaze_xyz[ok, :2].astype(float)
    v = np.zeros_like(xy)
    v[STEP:] = (xy[STEP:] - xy[:-STEP]) / ((t[STEP:] - t[:-STEP]) / 1e9)[:, None]
    r = xy - np.asarray(centre)
    rn = np.linalg.norm(r, axis=1) + 1e-9
    radial, speed = (v * r).sum(axis=1) / rn, np.linalg.norm(v, axis=1)
    out = np.zeros((len(t_first), len(NAMES)))
    for k, (a, b) in enumerate(zip(np.searchsorted(t, t_first),
                                   np.searchsorted(t, t_last, side='right'))):
        if b - a < 5:
            continue
        total, mid = speed[a:b].sum() + 1e-9, (a + b) // 2
        span = (t[b - 1] - t[a]) / 1e9 + 1e-9
        out[k] = (radial[a:b].mean(), radial[a:b].sum() / total,
                  np.linalg.norm(v[a:b].sum(axis=0)) / total,
                  ((xy[b - 1] - xy[a]) * r[mid] / rn[mid]).sum() / span, rn[a:b].mean())
    return out


def main() -> None:
    """Print the per-feature AUCs and the forests' AUCs with and without the features."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--recordings', type=int, default=8)
    p.add_argument('--minutes', type=float, default=2.0)
    a = p.parse_args()
    data = {sc: simulate_recordings(a.recordings, a.minutes, 5, seed, scenario=sc)
            for sc, seed in (('walk', 0), ('tabletop', 1))}
    w, h = data['walk'][0].width, data['walk'][0].height
    for dims in (2, 3):
        cfg = shipped_config(dims, w, h)
        sets: dict[str, dict[str, np.ndarray]] = {}
        for sc, recs in data.items():
            parts = []
            for rec in recs:
                win = labelled_windows([rec], cfg, 'drop').take(slice(None, None, 3))
                parts.append((moments_of(win.X, cfg.shape, cfg.n_events),
                              direction_features(rec, win.t_first, win.t_last,
                                                 (w / 2, h / 2)),
                              win.frame_label, win.recording))
            summary, direction, y, group = (np.concatenate(c) for c in zip(*parts))
            sets[sc] = {'summary': summary, 'with direction': np.hstack([summary, direction]),
                        'direction': direction, 'y': y, 'group': group}
            print(f'{dims}D {sc}, each feature alone: ' + ', '.join(
                f'{n} {roc_auc_score(y, direction[:, j]):.3f}' for j, n in enumerate(NAMES)))
        for what in ('summary', 'with direction'):
            aucs = scenario_aucs({sc: (s[what], s['y'], s['group']) for sc, s in sets.items()},
                                 summary_classifier)
            print(f'{dims}D {what}: frame AUC {auc_cells(aucs)}', flush=True)


if __name__ == '__main__':
    main()
