"""What the bundles answer on real gaze: the fixations of the real Invisible and Neon recordings.

    .venv/bin/python experiments/real_fixation_probe.py \
        [--export test/data/pupil_invisible_example] [--bundles models/gaze_2d.npz]
    .venv/bin/python experiments/real_fixation_probe.py --neon test/data/neon_demo_recording \
        [--bundles models/neon_3d.npz models/neon_2d.npz]

With ``--neon`` the recording is the real Neon recording of the pupil-labs-neon-recording
distribution (9 s, a seated wearer, eye state at 200 Hz; MIT, see its README), imported as
``import neon-recording`` does (z: the eye-state vergence depth, ``core/vergence.py``), its
fixations those the recording itself holds; the 3D bundles then read real vergence depth,
with the node's 2D fallback where the depth is not usable. Without ``--neon``:

The only real gaze the project has (17.6 s, a wearer looking from target to target on a
glassesValidator poster; MIT, see its README) has no object boxes, so no AUC can be
computed on it. Its fixations on the targets are what the fixation goal (a steady fixation
reads "object" >= 70 % of the time) is about, made by a real eye and a real tracker rather
than the simulator. The export is imported as ``import pupil-cloud`` does; every scene
frame with a full window is evaluated as ``predict`` (and the node) does; each is put in
a group by Pupil Cloud's own ``fixations.csv``: inside a fixation that has lasted at least
``--steady`` s at the frame, inside a younger one, or outside any fixation (saccades,
blinks). Prints, per bundle and group, the frames, the share flagged "object" (raw
``score > threshold`` and the published flag after the bundle's filter) and the median
score beside the threshold. Bundles of another camera are run with the gaze binned
relative to the recording's size (``predict --allow-resolution-mismatch``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.depth_fallback import load_fallback
from gaze_object_detector.data.importers.neon_recording import read_neon_recording
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.learning.scoring import predict_recording
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def fixation_age_s(t_ns: np.ndarray, fixations: Path) -> np.ndarray:
    """Seconds since the start of the fixation holding at each time; NaN outside any."""
    age = np.full(len(t_ns), np.nan)
    with open(fixations, newline='') as fh:
        for row in csv.DictReader(fh):
            start, end = int(row['start timestamp [ns]']), int(row['end timestamp [ns]'])
            inside = (t_ns >= start) & (t_ns <= end)
            age[inside] = (t_ns[inside] - start) / 1e9
    return age


def neon_fixation_age_s(t_ns: np.ndarray, folder: Path) -> np.ndarray:
    """Seconds since the start of the Neon recording's fixation at each time; NaN outside."""
    import pupil_labs.neon_recording as nr

    fixations = nr.open(folder).fixations
    age = np.full(len(t_ns), np.nan)
    for start, end in zip(np.asarray(fixations.start_time), np.asarray(fixations.stop_time)):
        inside = (t_ns >= start) & (t_ns <= end)
        age[inside] = (t_ns[inside] - start) / 1e9
    return age


def main() -> None:
    """Import the recording, evaluate every frame with each bundle, print the groups."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--export', type=Path, default=REPO / 'test/data/pupil_invisible_example')
    p.add_argument('--neon', type=Path, default=None,
                   help='a native Neon recording folder instead of the Invisible export')
    p.add_argument('--bundles', nargs='+', type=Path, default=None,
                   help='default: the three 2D bundles (Invisible export), or neon_3d and '
                        'neon_2d (--neon)')
    p.add_argument('--steady', type=float, default=0.5,
                   help='a fixation counts as held once it has lasted this long (s)')
    a = p.parse_args()
    if a.neon is not None:
        rec = read_neon_recording(a.neon).recordings[0]
        names, source = ['neon_3d', 'neon_2d'], a.neon
        inside = np.isfinite(neon_fixation_age_s(rec.gaze_t, a.neon))
        print(f'median eye-state depth within fixations: '
              f'{np.nanmedian(rec.gaze_xyz[inside, 2]):.3f} m')
    else:
        rec = import_pupil_cloud(a.export)
        names, source = ['gaze_2d', 'neon_2d', 'pupil_core_2d'], a.export
    bundles = a.bundles or [REPO / f'models/{name}.npz' for name in names]
    print(f'{source.name}: {len(rec.gaze_t)} gaze samples, {len(rec.frame_t)} scene frames, '
          f'{(rec.gaze_t[-1] - rec.gaze_t[0]) / 1e9:.1f} s (real; no object boxes)')
    print('| bundle | frames | raw flag "object" | published flag "object" | median score '
          '(threshold) |')
    print('|---|---:|---:|---:|---:|')
    for path in bundles:
        bundle = load_bundle(path)
        sibling = path.with_name(path.name.replace('_3d', '_2d'))   # as the node's fallback
        fallback = load_fallback(bundle, sibling) if sibling != path else None
        pred = predict_recording(rec, bundle, fallback=fallback)
        age = (neon_fixation_age_s(pred.t_end, a.neon) if a.neon is not None else
               fixation_age_s(pred.t_end, a.export / 'fixations.csv'))
        groups = {f'in a fixation >= {a.steady:g} s old': age >= a.steady,
                  f'in a fixation < {a.steady:g} s old': age < a.steady,
                  'outside fixations': np.isnan(age)}
        for name, rows in groups.items():
            n = int(rows.sum())
            if not n:
                print(f'| `{path.name}`, {name} | 0 | | | |')
                continue
            print(f'| `{path.name}`, {name} | {n} | {pred.detected[rows].mean():.0%} | '
                  f'{pred.flag[rows].mean():.0%} | {np.median(pred.score[rows]):.3f} '
                  f'({bundle.threshold:.3f}) |', flush=True)


if __name__ == '__main__':
    main()
