"""Where in the image, and how far away, a steady fixation reads "object": the probe moved.

    .venv/bin/python experiments/probe_fixation_map.py [models/gaze_2d.npz ...] [--depths 0.5 1.5]

The fixation probe (``data/simulate/probe.py``; ``bundle --probe``) holds one 3 s fixation
near the image centre at 1.5 m. This moves it: to the nine points of a 3 x 3 grid of the
image (at 1/6, 1/2 and 5/6 of its width and height) and, for bundles with depth, to each
of ``--depths`` metres. Everything else is the probe's: the same noise, the bundle's
threshold and flag filter, every sample evaluated by the node's ``OnlineDetector``. Prints
per bundle and depth the share of evaluations reading "object", as a 3 x 3 map (rows top
to bottom), and the probe's own point.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.data.simulate import probe
from gaze_object_detector.learning.bundle_report import object_share

REPO = Path(__file__).resolve().parents[1]
GRID = (1 / 6, 1 / 2, 5 / 6)


def main() -> None:
    """Run the moved fixation per bundle, depth and grid point; print the maps."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('bundles', nargs='*', type=Path,
                   default=sorted((REPO / 'models').glob('*.npz')))
    p.add_argument('--depths', nargs='+', type=float, default=[0.5, 0.8, 1.5, 3.0])
    a = p.parse_args()
    print('share of evaluations reading "object" (filtered flag); columns: left, centre, '
          'right; rows: top, middle, bottom')
    for path in a.bundles:
        bundle = load_bundle(path)
        depths = a.depths if bundle.config.dims == 3 else [probe.FIXATION_DEPTH_M]
        for depth in depths:
            own = object_share(bundle, 'fixation', depth_m=depth)
            rows = [' '.join(f'{object_share(bundle, "fixation", at=(x, y), depth_m=depth):4.0%}'
                             for x in GRID) for y in GRID]
            where = f'{depth:g} m' if bundle.config.dims == 3 else 'no depth'
            print(f'{path.name} {where}: probe point {own:.0%}; map ' + ' / '.join(rows),
                  flush=True)


if __name__ == '__main__':
    main()
