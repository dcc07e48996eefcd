"""Does the newest part of the window add to the summary? Frame AUCs with and without.

    .venv/bin/python experiments/probe_recent_samples.py [--recordings 15] [--minutes 5] \
        [--last 20]

The classifier answers "looking at an object now" (the newest frame's box), but the
heatmap summary weighs every sample of its T = 100 (0.5 s) alike, and of the event
features only the age of the current fixation looks at the newest samples first. This
probes per-window features of the newest ``--last`` valid samples (20: 100 ms at 200 Hz):
their mean position minus the whole window's (x, y as shares of the image; z in m with
depth), their spread per axis, and their path length. Simulated Pupil Invisible data,
walk (seed 0) and tabletop (seed 1), the shipped sizes by default, T = 100, the shipped
grids and summary columns (``events_moments``, ``tuned``), protocol phases dropped, every
3rd window, frame label. Prints the frame AUC of a forest with the shipped parameters on
the summary alone and with the recent-sample features added: within a scenario (5 folds,
recordings held out) and across (trained on one, tested on the other).
"""

from __future__ import annotations

import argparse

from _probes import (auc_cells, scenario_aucs, shipped_config, summary_classifier,
                     window_summary)
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.recording import Recording
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np


def recent_features(rec: Recording, t_first: np.ndarray, t_end: np.ndarray, dims: int,
                    last: int) -> np.ndarray:
    """Offset of the newest ``last`` samples' mean, their spread per axis, their path."""
    ok = np.isfinite(rec.gaze_xyz[:, :dims]).all(axis=1)
    t = rec.gaze_t[ok].astype(np.int64)
    xyz = rec.gaze_xyz[ok, :dims].astype(float) / np.array([rec.width, rec.height, 1.0][:dims])
    out = np.zeros((len(t_end), 2 * dims + 1))
    for k, (a, b) in enumerate(zip(np.searchsorted(t, t_first),
                                   np.searchsorted(t, t_end, side='right'))):
        if b - a < 5:
            continue
        recent = xyz[max(a, b - last):b]
        out[k, :dims] = recent.mean(axis=0) - xyz[a:b].mean(axis=0)
        out[k, dims:2 * dims] = recent.std(axis=0)
        out[k, -1] = np.linalg.norm(np.diff(recent[:, :2], axis=0), axis=1).sum()
    return out


def main() -> None:
    """Print the forests' AUCs with and without the recent-sample features."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--recordings', type=int, default=15)
    p.add_argument('--minutes', type=float, default=5.0)
    p.add_argument('--last', type=int, default=20, help='newest valid samples (20: 100 ms)')
    p.add_argument('--dims', nargs='+', type=int, default=[3, 2])
    a = p.parse_args()
    data = {sc: simulate_recordings(a.recordings, a.minutes, 5, seed, scenario=sc)
            for sc, seed in (('walk', 0), ('tabletop', 1))}
    w, h = data['walk'][0].width, data['walk'][0].height
    for dims in a.dims:
        cfg = shipped_config(dims, w, h)
        summary = window_summary(cfg)
        sets, labels = {}, {}
        for sc, recs in data.items():
            win = labelled_windows(recs, cfg, 'drop').take(slice(None, None, 3))
            recent = np.concatenate([
                recent_features(rec, win.t_first[win.recording == rec.recording_id],
                                win.t_end[win.recording == rec.recording_id], dims, a.last)
                for rec in recs])
            base = summary.transform(to_scipy(win.X))
            sets[sc] = {'summary': base, 'with recent samples': np.hstack([base, recent])}
            labels[sc] = (win.frame_label, win.recording)
        for what in ('summary', 'with recent samples'):
            aucs = scenario_aucs({sc: (v[what], *labels[sc]) for sc, v in sets.items()},
                                 summary_classifier)
            print(f'{dims}D {what}: frame AUC {auc_cells(aucs)}', flush=True)


if __name__ == '__main__':
    main()
