#!/usr/bin/env python3
"""Make the shipped bundles (models/*.npz) from simulated data, or check them against a fresh run.

    .venv/bin/python scripts/make_models.py [--data DIR] [--out models] [--only NAME ...]
    .venv/bin/python scripts/make_models.py --check [--only gaze_3d]

The one place the shipped bundles' recipe lives (models/README.md shows it): per camera, a
simulated walk dataset (seed 0) and a simulated tabletop dataset (seed 1), paper-sized
(15 recordings of 5 minutes, 5 subjects), then ``train`` on both with :data:`RECIPE`,
5-fold CV choosing the operating threshold and the flag filter; the 3D bundles with their
depth redrawn by :func:`depth_models` (the camera's tracker's depth, a constant depth and
sd(log) 0.3 noise), the 2D classifiers without the window's position
(:data:`DIMS_OPTIONS`). Every bundle is trained on SIMULATED data only.

``--check`` re-simulates the data and retrains each named bundle (without CV: the forests
are what the CV does not change) into a temporary folder, then scores the shipped bundle
and the fresh one on an independent simulated recording of their camera. The shipped
bundle is what its command makes when the two agree within :data:`SCORE_ATOL` on all but
:data:`MAX_DIFFERENT` of the windows, and their training counts within
:data:`COUNT_RTOL` (another CPU changes the last bits of the simulated floats, which can
move a rare window across a label edge or a split; it must not change more).
``scripts/test.sh`` runs ``--check --only gaze_3d`` (the Pupil Invisible 3D bundle) in CI.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile

from gaze_object_detector.cli.main import main as cli
from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.data.simulate.depth import CAMERA_DEFAULT_DEPTH
import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: Bundle name prefix -> simulator camera.
CAMERAS = {'gaze': 'pupil-invisible', 'neon': 'neon', 'pupil_core': 'pupil-core'}
#: Scenario -> simulator seed of its dataset.
SCENARIOS = {'walk': 0, 'tabletop': 1}
#: Grid per heatmap dimension.
GRIDS = {3: 20, 2: 30}
#: The ``train`` options of every shipped bundle (besides --dims, --grid and --cv).
RECIPE = ['--classifier', 'events_moments', '--regressor', 'moments', '--preset', 'tuned',
          '--window', '100', '--stride', '4', '--protocol-phases', 'drop', '--label', 'frame']
#: The 3D bundles' training depth besides their camera's own (``train --depth-model``; the
#: datasets are simulated with the ``clean`` depth, redrawn once per model): a constant
#: depth (a monocular mapper) and heavy-tailed sd(log) 0.3 noise, so the 3D bundles do not
#: invert on worse depth than their camera's (docs/results.md, section 9).
DEPTH_EXTRA = ['constant', 'lognormal:0.3']
#: The Invisible gives no depth: its 3D bundle is trained as if a vergence source were added.
NO_DEPTH_STANDIN = 'vergence'
#: Further ``train`` options per heatmap dimension: the 2D classifiers see no window
#: position (``--position-free``), so they learn no prior of where the simulator puts
#: objects (docs/results.md, section 9: the fixation map flat).
DIMS_OPTIONS = {3: [], 2: ['--position-free']}


def depth_models(prefix: str, dims: int) -> list[str]:
    """Return the ``--depth-model`` list of bundle ``<prefix>_<dims>d`` (none in 2D)."""
    if dims != 3:
        return []
    own = CAMERA_DEFAULT_DEPTH[CAMERAS[prefix]]
    return [NO_DEPTH_STANDIN if own == 'none' else own] + DEPTH_EXTRA


CV = 5
SCORE_ATOL = 1e-6
MAX_DIFFERENT = 0.01
COUNT_RTOL = 0.001


def bundle_names() -> list[str]:
    """Every shipped bundle's name, ``<camera prefix>_<dims>d``."""
    return [f'{prefix}_{dims}d' for prefix in CAMERAS for dims in (3, 2)]


def datasets(data: Path, camera: str) -> list[Path]:
    """Simulate (once; reused when present) the camera's walk and tabletop datasets."""
    out = []
    for scenario, seed in SCENARIOS.items():
        folder = data / f'{scenario}_{camera}'
        if not (folder / 'rec14' / 'recording.json').is_file():
            args = ['simulate', '--out', str(folder), '--scenario', scenario, '--camera', camera,
                    '--seed', str(seed), '--depth-model', 'clean', '--force']
            print('$ gaze-object-detector ' + ' '.join(args), flush=True)
            if cli(args) != 0:
                raise SystemExit(f'make_models: simulate failed for {folder}')
        out.append(folder)
    return out


def train(name: str, data: Path, out: Path, cv: int) -> Path:
    """Train bundle ``name`` into ``out`` (a folder) with the shipped recipe."""
    prefix, dims = name.rsplit('_', 1)
    dims_n = int(dims[0])
    depth = depth_models(prefix, dims_n)
    args = ['train', *map(str, datasets(data, CAMERAS[prefix])), *RECIPE, '--dims', str(dims_n),
            '--grid', str(GRIDS[dims_n]), '--cv', str(cv), '--out', str(out / f'{name}.npz'),
            '--force', *DIMS_OPTIONS[dims_n],
            *(['--depth-model', ','.join(depth)] if depth else [])]
    print('$ gaze-object-detector ' + ' '.join(args), flush=True)
    if cli(args) != 0:
        raise SystemExit(f'make_models: train failed for {name}')
    return stamp(out / f'{name}.npz', name)


def stamp(path: Path, name: str) -> Path:
    """Store in the bundle the command that makes it again (``made_by``); return its path.

    Its ``command`` is the ``train`` run on this script's temporary data folders; this one
    re-simulates them and can be run as it stands.
    """
    bundle = load_bundle(path)
    bundle.metadata['made_by'] = (f'python scripts/make_models.py --only {name} (simulated '
                                  f'{CAMERAS[name.rsplit("_", 1)[0]]} data: walk seed '
                                  f'{SCENARIOS["walk"]}, tabletop seed '
                                  f'{SCENARIOS["tabletop"]})')
    return save_bundle(bundle, path)


def compare(shipped: Path, fresh: Path) -> list[str]:
    """How the fresh bundle differs from the shipped one beyond the tolerances."""
    a, b = load_bundle(shipped), load_bundle(fresh)
    problems = []
    if a.config != b.config:
        problems.append(f'feature config {a.config} != {b.config}')
        return problems
    counts = ('windows', 'positive', 'regression_windows')
    for key in counts:
        x, y = a.metadata['training'].get(key), b.metadata['training'].get(key)
        if x is None or y is None or abs(x - y) > COUNT_RTOL * max(x, y):
            problems.append(f'training {key}: {x} != {y}')
    prefix = shipped.stem.rsplit('_', 1)[0]
    rec = simulate_recordings(2, minutes=1.0, subjects=2, seed=2027,
                              camera=CAMERAS[prefix])
    win = labelled_windows(rec, a.config)
    sa, _, box_a = a.predict(win.X)
    sb, _, box_b = b.predict(win.X)
    for what, x, y in (('score', sa, sb), ('box', box_a, box_b)):
        diff = np.abs(np.asarray(x, float) - np.asarray(y, float)).reshape(len(win), -1)
        share = float((diff > SCORE_ATOL).any(axis=1).mean())
        print(f'{shipped.name}: {what} of {len(win)} windows: {share:.2%} differ by more than '
              f'{SCORE_ATOL:g} (max {diff.max():.1e})')
        if share > MAX_DIFFERENT:
            problems.append(f'{what}: {share:.2%} of windows differ (at most '
                            f'{MAX_DIFFERENT:.0%})')
    return problems


def main() -> int:
    """Make or check the named bundles."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--data', type=Path, default=None,
                    help='simulated datasets, reused when present (default: a temporary '
                         'folder)')
    ap.add_argument('--out', type=Path, default=REPO / 'models')
    ap.add_argument('--only', nargs='+', choices=bundle_names(), default=bundle_names())
    ap.add_argument('--check', action='store_true',
                    help='retrain into a temporary folder and compare with --out')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp) / 'data'
        if not args.check:
            for name in args.only:
                train(name, data, args.out, CV)
            return 0
        failed = False
        for name in args.only:
            fresh = train(name, data, Path(tmp), 0)
            problems = compare(args.out / f'{name}.npz', fresh)
            print(f'{name}: ' + ('the same run, within tolerance' if not problems else
                                 'DIFFERENT: ' + '; '.join(problems)), flush=True)
            failed |= bool(problems)
        return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
