#!/usr/bin/env python3
"""How often a held fixation is an object in simulated training windows (the 2D probe question).

    .venv/bin/python experiments/fixation_prior.py DATA/walk_pupil-invisible \
        DATA/tabletop_pupil-invisible [--stride 4]

Per dataset and for all together: windows of the shipped 2D recipe (T = 100, protocol phases
dropped, every ``--stride``-th window, the camera's event features), then the share of
windows whose newest frame has a box among those whose current I-VT fixation has lasted at
least 0.5 / 1 / 2 s (``fix_age``), and among "steady" ones (``fix_age`` >= 0.5 s and
dispersion < 1 deg), beside the share of all windows. Without depth this is what a window
of a held fixation tells a classifier. Reads only; SIMULATED data in the shipped recipe.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gaze_object_detector.core.events import event_names
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.learning.cv import read_recordings
from gaze_object_detector.learning.methods import with_events
from gaze_object_detector.learning.training import dataset_windows


def report(name: str, folders: list[Path], stride: int) -> list[str]:
    """Return the lines of one group of datasets."""
    recs = read_recordings(folders)
    cfg = with_events(FeatureConfig(dims=2, grid=30, window=100, width=recs[0].width,
                                    height=recs[0].height), 'events_moments')
    win = dataset_windows(recs, cfg, 'drop').take(slice(None, None, stride))
    events = win.X.toarray()[:, cfg.n_cells:]
    names = event_names(2)
    age, disp = events[:, names.index('fix_age')], events[:, names.index('dispersion')]
    y = win.frame_label.astype(bool)
    lines = [f'{name}: {len(win)} windows, {y.mean():.1%} with an object']
    for what, rows in ([(f'fix_age >= {s:g} s', age >= s) for s in (0.5, 1.0, 2.0)]
                       + [('steady (fix_age >= 0.5 s, dispersion < 1 deg)',
                           (age >= 0.5) & (disp < 1.0))]):
        share = f'{y[rows].mean():.1%}' if rows.any() else '-'
        lines.append(f'  {what}: {rows.mean():.2%} of windows, {share} with an object')
    return lines


def main() -> int:
    """Print the shares per dataset and for all of them."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('datasets', type=Path, nargs='+')
    ap.add_argument('--stride', type=int, default=4)
    args = ap.parse_args()
    groups = [(d.name, [d]) for d in args.datasets]
    if len(args.datasets) > 1:
        groups.append(('all', list(args.datasets)))
    for name, folders in groups:
        print('\n'.join(report(name, folders, args.stride)), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
