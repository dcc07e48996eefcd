"""Is the shipped classifier short of capacity? Other learners on the same window summary.

    .venv/bin/python experiments/probe_capacity.py [--recordings 15] [--minutes 5] [--dims 3 2]

The shipped classifier (``events_moments``, ``tuned``) is a 20-tree forest, depth <= 10,
min. leaf 20, on the window summary (heatmap moments and the eye-movement event features
without the saccade-size ones). This fits other learners on exactly those columns (the
shipped pipeline's own ``HeatmapMoments`` step makes them): larger and deeper forests,
extremely randomised trees and scikit-learn's histogram gradient boosting, with their
defaults or the settings named in :data:`LEARNERS`, nothing tuned on the test folds.
Simulated Pupil Invisible data, walk (seed 0) and tabletop (seed 1), the shipped sizes by
default (15 x 5 min, 5 subjects), T = 100, 3D G = 20, 2D G = 30, protocol phases dropped,
every 3rd window, frame label (``experiments/eval_events.py``'s set-up). Prints the frame ROC
AUC within each scenario (5 folds, recordings held out, mean) and across (trained on one,
tested on the other), and the fit time (noisy here; only the order of magnitude counts).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import time
from typing import Any

from _probes import auc_cells, scenario_aucs, shipped_config, window_summary
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.sparse import to_scipy
from sklearn.ensemble import (ExtraTreesClassifier, HistGradientBoostingClassifier,
                              RandomForestClassifier)

#: Name -> a fresh learner. The first is the shipped forest's settings.
LEARNERS: dict[str, Callable[[], Any]] = {
    'forest 20 trees, depth 10, leaf 20 (shipped)': lambda: RandomForestClassifier(
        20, min_samples_leaf=20, max_depth=10, random_state=0),
    'forest 20 trees, depth 14, leaf 10': lambda: RandomForestClassifier(
        20, min_samples_leaf=10, max_depth=14, random_state=0),
    'forest 200 trees, leaf 20': lambda: RandomForestClassifier(
        200, min_samples_leaf=20, random_state=0),
    'extra trees 200, leaf 10': lambda: ExtraTreesClassifier(
        200, min_samples_leaf=10, random_state=0),
    'gradient boosting (defaults)': lambda: HistGradientBoostingClassifier(random_state=0),
}


def main() -> None:
    """Simulate, summarise once, then fit every learner on the same columns."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--recordings', type=int, default=15)
    p.add_argument('--minutes', type=float, default=5.0)
    p.add_argument('--dims', nargs='+', type=int, default=[3, 2])
    p.add_argument('--folds', type=int, default=5)
    a = p.parse_args()
    data = {sc: simulate_recordings(a.recordings, a.minutes, 5, seed, scenario=sc,
                                    camera='pupil-invisible')
            for sc, seed in (('walk', 0), ('tabletop', 1))}
    w, h = data['walk'][0].width, data['walk'][0].height
    for dims in a.dims:
        config = shipped_config(dims, w, h)
        summary = window_summary(config)
        win = {sc: labelled_windows(recs, config, 'drop').take(slice(None, None, 3))
               for sc, recs in data.items()}
        X = {sc: summary.transform(to_scipy(v.X)) for sc, v in win.items()}
        y = {sc: v.frame_label for sc, v in win.items()}
        print(f'{dims}D: {X["walk"].shape[1]} summary columns; windows walk {len(y["walk"])}, '
              f'tabletop {len(y["tabletop"])}', flush=True)
        sets = {sc: (X[sc], y[sc], win[sc].recording) for sc in win}
        for name, make in LEARNERS.items():
            t0 = time.perf_counter()
            cells = auc_cells(scenario_aucs(sets, make, a.folds))
            print(f'{dims}D {name}: frame AUC {cells} ({time.perf_counter() - t0:.0f} s)',
                  flush=True)


if __name__ == '__main__':
    main()
