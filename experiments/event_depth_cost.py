#!/usr/bin/env python3
"""Per-sample CPU cost of the event columns' robust depth statistics against the raw ones.

    .venv/bin/python experiments/event_depth_cost.py [--rounds 9] [--minutes 1]
        [--bundles OLD.npz NEW.npz]

A simulated Neon walk (seed 5, ``vergence`` depth) goes sample by sample through
``SlidingEvents.push`` with ``depth_stats`` ``raw`` and ``robust`` and, with ``--bundles``,
through ``OnlineDetector.push`` of the two bundles (the node's call: heatmap, events,
schedule, prediction). The rounds alternate between the variants; the fastest round of
each counts, in CPU time (``time.process_time``: on a shared machine wall clock swings by
20 % or more). Prints the microseconds per sample and the ratios (docs/evaluation.md,
section 9). SIMULATED data.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import Callable

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.events import EventConfig, SlidingEvents
from gaze_object_detector.data.simulate.dataset import simulate_recordings


def main() -> None:
    """Print the fastest round per variant and the ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rounds', type=int, default=9)
    ap.add_argument('--minutes', type=float, default=1.0)
    ap.add_argument('--bundles', nargs=2, default=None, metavar=('OLD', 'NEW'))
    a = ap.parse_args()
    rec = simulate_recordings(1, minutes=a.minutes, subjects=1, seed=5, camera='neon',
                              scenario='walk', depth_model='vergence')[0]
    t = rec.gaze_t.tolist()
    xyz = rec.gaze_xyz.tolist()
    ok = [all(math.isfinite(v) for v in p) for p in xyz]
    base = EventConfig.for_camera(rec.width, rec.height)

    def events(stats: str) -> Callable[[], None]:
        def run() -> None:
            ev = SlidingEvents(dataclasses.replace(base, depth_stats=stats), 100, None, True)
            for ti, (x, y, z), good in zip(t, xyz, ok):
                if good:
                    ev.push(ti, x, y, z)
        return run

    def detector(path: str) -> Callable[[], None]:
        bundle = load_bundle(path)

        def run() -> None:
            det = OnlineDetector(bundle)
            for ti, (x, y, z) in zip(t, xyz):
                det.push(ti, x, y, z)
        return run

    runs = {'events raw': events('raw'), 'events robust': events('robust')}
    if a.bundles:
        runs.update({'push old': detector(a.bundles[0]), 'push new': detector(a.bundles[1])})
    best = dict.fromkeys(runs, math.inf)
    for _ in range(max(a.rounds, 1)):
        for name, run in runs.items():
            c0 = time.process_time()
            run()
            best[name] = min(best[name], (time.process_time() - c0) / len(t))
    print(f'{len(t)} samples, fastest of {a.rounds} alternating rounds, CPU time, '
          'SIMULATED data')
    for name, value in best.items():
        print(f'{name:14s} {value * 1e6:7.2f} us per sample')
    print(f"events robust / raw {best['events robust'] / best['events raw']:.3f}")
    if a.bundles:
        print(f"OnlineDetector.push new / old {best['push new'] / best['push old']:.3f}")


if __name__ == '__main__':
    main()
