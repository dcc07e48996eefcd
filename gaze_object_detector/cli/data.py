"""Verbs on recordings: inspect, features, import, simulate, simulate-compare."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gaze_object_detector.cli.args import add_feature_args, feature_config, positive_int
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.ranges import MINUTES, SEED, SHARE


def _add_data_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('inspect', help='statistics of a dataset in the native layout')
    p.add_argument('dataset', type=Path)
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.set_defaults(func=_run_inspect)

    p = sub.add_parser('features', help='heatmap windows of a dataset into an .npz file')
    p.add_argument('dataset', type=Path)
    add_feature_args(p, window_default=None, grid_default=None)
    p.add_argument('--out', type=Path, required=True, help='output .npz file')
    p.add_argument('--sparse', action='store_true',
                   help='store X as CSR arrays (X_data, X_indices, X_indptr) for large grids')
    p.add_argument('--protocol-phases', choices=('drop', 'keep'), default='drop',
                   help="'drop' (default) windows that overlap a protocol phase "
                        "(recording.json 'protocol'), or 'keep' them")
    p.add_argument('--force', action='store_true', help='replace an existing output file')
    p.set_defaults(func=_run_features)

    _add_import_command(sub)


def _add_import_command(sub: argparse._SubParsersAction) -> None:
    from gaze_object_detector.data.importers import IMPORTERS

    p = sub.add_parser('import', help='import a recording of another format into the native '
                                      'layout (one sub-command per format)')
    formats = p.add_subparsers(dest='format', metavar='FORMAT', required=True)
    for name, module in IMPORTERS.items():
        f = formats.add_parser(name, help=module.SUMMARY, description=module.SUMMARY)
        f.add_argument('source', type=Path, help='export folder or file of this format')
        f.add_argument('--out', type=Path, required=True, help='dataset folder to add to')
        f.add_argument('--force', action='store_true', help='replace existing recordings')
        module.add_arguments(f)
        f.set_defaults(func=_run_import, importer=module)


def _run_inspect(args: argparse.Namespace) -> int:
    from gaze_object_detector.data.stats import dataset_stats, format_stats

    stats = dataset_stats(args.dataset)
    print(json.dumps(stats, indent=1) if args.json else format_stats(stats))
    return 0


def _run_features(args: argparse.Namespace) -> int:
    from gaze_object_detector.data.stats import write_features

    summary = write_features(args.dataset, args.out, lambda w, h: feature_config(args, w, h),
                             sparse=args.sparse, protocol_phases=args.protocol_phases,
                             force=args.force)
    print(f'features: {summary}')
    return 0


def _run_import(args: argparse.Namespace) -> int:
    import sys

    from gaze_object_detector._fs import check_output
    from gaze_object_detector.data.recording import check_writable, write_recording

    options = {k: v for k, v in vars(args).items() if k not in ('func', 'importer')}
    inputs = [args.source] + [v for k, v in options.items() if isinstance(v, Path) and k != 'out']
    result = args.importer.load(args.source, options)
    for recording in result.recordings:   # every check before the first write
        target = check_writable(recording, args.out, overwrite=args.force)
        check_output(target, inputs, force=True, what='recording folder')
    for line in result.dropped:
        print(f'warning: {line}', file=sys.stderr)
    for recording in result.recordings:
        target = write_recording(recording, args.out, overwrite=args.force)
        print(f'import: {len(recording.gaze_t)} gaze samples, {len(recording.frame_t)} scene '
              f'frames, {len(recording.box_t)} boxes -> {target}')
    return 0


def _depth_model(text: str) -> str:
    """Argparse type of ``--depth-model``: ``camera`` or a depth model's name."""
    from gaze_object_detector.data.simulate.depth import check_depth_model

    if text == 'camera':
        return text
    try:
        return check_depth_model(text)
    except GazeDetectorError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


def _add_simulate_commands(sub: argparse._SubParsersAction) -> None:
    from gaze_object_detector.data.simulate.camera import CAMERAS, DEFAULT_CAMERA
    from gaze_object_detector.data.simulate.depth import CAMERA_DEFAULT_DEPTH
    from gaze_object_detector.data.simulate.scenarios import SCENARIOS

    trackers = ', '.join(f'{k}: {v}' for k, v in CAMERA_DEFAULT_DEPTH.items())
    p = sub.add_parser('simulate', help='write a simulated dataset (native layout): subjects '
                                        'walking freely or seated at a table with a robot')
    p.add_argument('--out', type=Path, required=True, help='dataset folder to create')
    p.add_argument('--scenario', choices=list(SCENARIOS), default='walk',
                   help="what the wearers do (walk: the paper's study; tabletop: seated "
                        'beside a robot); default walk')
    p.add_argument('--camera', choices=list(CAMERAS), default=DEFAULT_CAMERA,
                   help='scene camera: resolution and field of view (default '
                        f'{DEFAULT_CAMERA})')
    p.add_argument('--depth-model', type=_depth_model, default='camera',
                   metavar='{camera,clean,vergence,constant,none,lognormal:SD}',
                   help='the depth the tracker reports (docs/simulator.md): camera = the '
                        f"camera's tracker's ({trackers}); clean = the old 7%% noise; "
                        'lognormal:SD = heavy-tailed noise with sd SD of log depth '
                        '(default camera)')
    p.add_argument('--recordings', type=positive_int, default=15,
                   help='number of recordings (15, as in the paper)')
    p.add_argument('--minutes', type=MINUTES, default=5.0,
                   help=f'minutes per recording (5; at most {MINUTES.hi:g})')
    p.add_argument('--subjects', type=positive_int, default=5,
                   help='number of subjects, assigned round robin (5)')
    p.add_argument('--seed', type=SEED, default=0, help='random seed, 0 to 2**32-1 (0)')
    p.add_argument('--object-share', type=SHARE, default=0.27,
                   help='fraction of scene frames with a looked-at object (0.27)')
    p.add_argument('--no-protocol', dest='protocol', action='store_false',
                   help='no calibration/validation phases at the start and end')
    p.add_argument('--force', action='store_true',
                   help='replace a non-empty --out (only if it holds just recordings)')
    p.set_defaults(func=_run_simulate)

    p = sub.add_parser('simulate-compare',
                       help='compare simulated gaze dynamics with a real Pupil Invisible '
                            'export (Markdown table, optional figure)')
    p.add_argument('--real', type=Path, default=None,
                   help='Pupil Cloud export folder (gaze.csv, fixations.csv, blinks.csv); '
                        "default: the source tree's test/data/pupil_invisible_example")
    p.add_argument('--seed', type=SEED, default=0, help='seed of the simulated recordings (0)')
    p.add_argument('--recordings', type=positive_int, default=5,
                   help='simulated recordings to compare (5)')
    p.add_argument('--minutes', type=MINUTES, default=5.0,
                   help='minutes per simulated recording (5)')
    p.add_argument('--out', type=Path, default=None,
                   help='also write a figure (PNG) here, e.g. docs/figures/simulator_vs_real.png')
    p.add_argument('--force', action='store_true', help='replace an existing --out')
    p.set_defaults(func=_run_simulate_compare)


def _run_simulate(args: argparse.Namespace) -> int:
    import time

    from gaze_object_detector.data.simulate.dataset import simulate_dataset
    from gaze_object_detector.data.simulate.depth import resolve_depth_model

    start = time.perf_counter()
    paths = simulate_dataset(args.out, recordings=args.recordings, minutes=args.minutes,
                             subjects=args.subjects, seed=args.seed,
                             object_share=args.object_share, force=args.force,
                             protocol=args.protocol, scenario=args.scenario,
                             camera=args.camera, depth_model=args.depth_model)
    depth = resolve_depth_model(args.depth_model, args.camera)
    print(f'simulate: {len(paths)} simulated recordings ({args.scenario}, {args.camera}, '
          f'depth {depth}, {args.minutes:g} min, '
          f'{args.subjects} subjects, seed {args.seed}) -> {args.out} '
          f'in {time.perf_counter() - start:.1f} s')
    return 0


def _run_simulate_compare(args: argparse.Namespace) -> int:
    from gaze_object_detector._fs import check_outputs
    from gaze_object_detector.data.simulate.compare_real import compare

    check_outputs({'--out': (args.out, ('.png',))}, [args.real] if args.real else [],
                  args.force)
    real = args.real
    if real is None:
        from gaze_object_detector.resources import SOURCE_ROOT

        real = SOURCE_ROOT / 'test' / 'data' / 'pupil_invisible_example'
        if not real.is_dir():
            raise GazeDetectorError(f'simulate-compare: no example export at {real} (it ships '
                                    'with the source tree only); give --real EXPORT_DIR')
    table = compare(real, seed=args.seed, recordings=args.recordings,
                    minutes=args.minutes, figure=args.out)
    print(table)
    if args.out:
        print(f'\nfigure: {args.out}')
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this group's verbs to the top-level sub-parsers."""
    _add_data_commands(sub)
    _add_simulate_commands(sub)
