"""How ``core/depth_signal`` judges each kind of depth a tracker gives: the calibration table.

    .venv/bin/python experiments/calibrate_depth_watch.py [--minutes 1] [--seeds 101 102 103] \
        [--cameras neon pupil-core] [--recording test/data/neon_demo_recording]

For every camera, scenario (walk, tabletop) and depth model of the simulator
(``data/simulate/depth.py``: clean, vergence, constant, none), ``--seeds`` recordings of
``--minutes`` each are simulated; of each, the samples with a gaze point go through
:func:`~gaze_object_detector.core.depth_signal.depth_kind` (offline) and
:func:`~gaze_object_detector.core.depth_fallback.usable_mask` (the node's per-sample
choice). One Markdown row per cell: the kinds, the spread (sd of log depth) range, the
share of samples the 3D bundle would answer (range over the recordings) and the switches
per recording. Then the same for a monocular mapper's stream made by hand (0.6 m with
+-8 % uniform noise, 60 s at 200 Hz) and, when ``pupil_labs.neon_recording`` imports, the
real Neon recording's eye-state vergence depth (``import neon-recording``). Simulated rows
are simulated data, not measurements; docs/node.md ("Depth fallback") quotes the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gaze_object_detector.core.depth_fallback import usable_mask
from gaze_object_detector.core.depth_signal import depth_kind, depth_spread
from gaze_object_detector.data.simulate.depth import DEPTH_MODELS
from gaze_object_detector.data.simulate.simulation import simulate_recording
import numpy as np

HEADER = ('| source | scenario | depth | kinds | spread (sd of log depth) | 3D answers '
          '(share of samples) | switches |')


def _row(source: str, scenario: str, model: str, streams: list[np.ndarray]) -> str:
    """Return one table row for ``streams`` (each n x 3, the samples with a gaze point)."""
    kinds = [depth_kind(s[:, 2]) for s in streams]
    spreads = [depth_spread(s[:, 2]) for s in streams]
    masks = [usable_mask(s) for s in streams]
    shares = [float(m.mean()) for m in masks]
    switches = [int(np.sum(m[1:] != m[:-1])) for m in masks]
    finite = [v for v in spreads if v == v]
    spread = f'{min(finite):.3f}-{max(finite):.3f}' if finite else 'n/a'
    return (f'| {source} | {scenario} | {model} | {", ".join(sorted(set(kinds)))} | {spread} '
            f'| {min(shares):.2f}-{max(shares):.2f} | {" ".join(map(str, switches))} |')


def _with_point(xyz: np.ndarray) -> np.ndarray:
    return xyz[np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1])]


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=1.0)
    parser.add_argument('--seeds', type=int, nargs='+', default=[101, 102, 103])
    parser.add_argument('--cameras', nargs='+', default=['neon', 'pupil-core'])
    parser.add_argument('--recording', type=Path,
                        default=Path(__file__).resolve().parents[1] / 'test' / 'data' /
                        'neon_demo_recording')
    args = parser.parse_args()
    print(HEADER)
    print('|---|---|---|---|---|---|---|')
    for camera in args.cameras:
        for scenario in ('walk', 'tabletop'):
            for model in DEPTH_MODELS:
                streams = [_with_point(simulate_recording(
                    'c', 's1', seed=seed, minutes=args.minutes, scenario=scenario,
                    camera=camera, depth_model=model).gaze_xyz) for seed in args.seeds]
                print(_row(f'simulated {camera}', scenario, model, streams))
    rng = np.random.default_rng(0)
    n = 12000
    mapper = np.column_stack([np.full(n, 500.0), np.full(n, 500.0),
                              0.6 * (1.0 + rng.uniform(-0.08, 0.08, n))])
    print(_row('hand-made', '-', 'monocular mapper 0.6 m +-8 %', [mapper]))
    try:
        from gaze_object_detector.data.importers.neon_recording import read_neon_recording
        rec = read_neon_recording(args.recording).recordings[0]
    except Exception as err:  # noqa: B902 - the library or the recording may be absent
        print(f'(real Neon recording not read: {type(err).__name__}: {err})')
        return
    print(_row(f'real Neon ({args.recording.name})', '-', 'eye-state vergence',
               [_with_point(rec.gaze_xyz)]))


if __name__ == '__main__':
    main()
