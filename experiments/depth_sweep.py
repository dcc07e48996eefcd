#!/usr/bin/env python3
"""How a 3D bundle and its 2D sibling do as the depth gets worse: a sweep on a new world.

    .venv/bin/python experiments/depth_sweep.py models/neon_3d.npz [--sibling models/neon_2d.npz]
        [--recordings 2] [--minutes 2] [--seeds 900 901] [--levels 0 0.08 0.16 0.3 0.5]

Simulates an independent world of the bundle's camera (the camera whose resolution the
bundle has): per scenario (walk, then tabletop) ``--recordings`` recordings of ``--minutes``
with the seeds ``--seeds`` (not the training seeds 0 / 1 of scripts/make_models.py). Then it
redraws the recordings' depth (the recorded depth taken as the noise-free distance;
``data/simulate/depth.py``) at each sd(log depth) of ``--levels`` (``0``: the recorded,
clean depth as it is; others ``lognormal:SD``), then ``vergence``, ``constant`` and
``none``, and prints
per scenario and level, outside the protocol phases, the frame ROC AUC of the 3D bundle
beside the majority baseline and balanced accuracy of its published flag, and the same for
the 2D sibling (which reads no depth, so it is run once). A 3D bundle gets no window where
no sample has depth (``none``): its row says so. Every figure is from SIMULATED data.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from gaze_object_detector.core.bundle import Bundle, load_bundle
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.data.recording import Recording
from gaze_object_detector.data.simulate.camera import CAMERAS
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.scoring import predict_recording, Predictions
from gaze_object_detector.learning.training import redraw_depth

SCENARIOS = ('walk', 'tabletop')
LEVELS = [0.0, 0.08, 0.16, 0.3, 0.5]
#: Seed of the depth redraw (the recordings' own seeds are ``--seeds``).
DEPTH_SEED = 7


def camera_of(bundle: Bundle, path: Path) -> str:
    """Return the simulated camera of the bundle's resolution."""
    for name, cam in CAMERAS.items():
        if (cam.width, cam.height) == (bundle.config.width, bundle.config.height):
            return name
    raise GazeDetectorError(f'{path}: no simulated camera is {bundle.config.width}x'
                            f'{bundle.config.height}')


def figures(bundle: Bundle, recs: list[Recording]) -> str:
    """Return frame AUC, majority baseline and balanced accuracy outside the protocol phases."""
    p = Predictions.concat([predict_recording(r, bundle) for r in recs])
    p = p.take(~p.protocol)
    if not len(p):
        return 'no window (no sample with depth)'
    m = binary_metrics(p.frame_label, p.flag, p.score)
    return (f'AUC {m["roc_auc"]:.3f}  flag accuracy {m["accuracy"]:.3f} (majority '
            f'{m["majority"]:.3f})  balanced {m["balanced_accuracy"]:.3f}  ({len(p)} frames)')


def level_models(levels: list[float]) -> list[tuple[str, str | None]]:
    """Return (label, depth model) per sweep level; None keeps the recorded depth."""
    out: list[tuple[str, str | None]] = [
        (f'sd(log) {sd:g}', None if sd == 0 else f'lognormal:{sd:g}') for sd in levels]
    return out + [('vergence', 'vergence'), ('constant', 'constant'), ('none', 'none')]


def main(argv: list[str] | None = None) -> int:
    """Simulate, redraw the depth per level, print the figures of both bundles."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('bundle', type=Path, help='a 3D bundle')
    ap.add_argument('--sibling', type=Path, default=None,
                    help='its 2D sibling (default: the same name with _2d for _3d)')
    ap.add_argument('--recordings', type=int, default=2)
    ap.add_argument('--minutes', type=float, default=2.0)
    ap.add_argument('--seeds', type=int, nargs=2, default=[900, 901], metavar=('WALK', 'TABLE'))
    ap.add_argument('--levels', type=float, nargs='+', default=LEVELS)
    a = ap.parse_args(argv)
    try:
        b3 = load_bundle(a.bundle)
        if b3.config.dims != 3:
            raise GazeDetectorError(f'{a.bundle}: a 3D bundle, not {b3.config.dims}D')
        sibling = a.sibling or a.bundle.with_name(a.bundle.name.replace('_3d', '_2d'))
        b2 = load_bundle(sibling) if sibling.is_file() else None
        cam = camera_of(b3, a.bundle)
        print(f'{a.bundle.name} (2D sibling: {sibling.name if b2 else "none"}) on SIMULATED '
              f'{cam} worlds: {a.recordings} x {a.minutes:g} min per scenario, seeds '
              f'{a.seeds}; outside the protocol phases', flush=True)
        for scenario, seed in zip(SCENARIOS, a.seeds):
            recs = simulate_recordings(a.recordings, minutes=a.minutes,
                                       subjects=min(a.recordings, 5), seed=seed,
                                       camera=cam, scenario=scenario, depth_model='clean')
            if b2 is not None:
                print(f'{scenario} 2D sibling: {figures(b2, recs)}', flush=True)
            for label, model in level_models(a.levels):
                redrawn = recs if model is None else redraw_depth(recs, [model], DEPTH_SEED)
                print(f'{scenario} 3D {label}: {figures(b3, redrawn)}', flush=True)
    except GazeDetectorError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
