"""The ``gaze-object-detector`` command: argparse in, exit code out.

This is the only module that turns the package's errors into messages and exit codes:
0 success, 1 a :class:`~gaze_object_detector.errors.GazeDetectorError` (bad input, printed
as one line ``error: ...``), 2 usage errors (argparse), 130 interrupted.

Each area registers its sub-commands in its own section below (``_add_*``); handlers only
parse arguments, call the library and print.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import os
from pathlib import Path
import sys
from typing import Any

from gaze_object_detector import __version__
from gaze_object_detector.errors import GazeDetectorError

# Every process that starts rclpy stays on loopback unless the user chose otherwise.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} must be at least 1')
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be > 0')
    return value


def _add_feature_args(parser: argparse.ArgumentParser, window_default: int | None = 300,
                      grid_default: int | None = 10) -> None:
    """Arguments that define a heatmap feature (shared by features/train/...)."""
    parser.add_argument('--window', type=_positive_int, default=window_default,
                        required=window_default is None,
                        help='window length T in gaze samples (200 Hz: T/200 s)')
    parser.add_argument('--grid', type=_positive_int, default=grid_default,
                        required=grid_default is None, help='grid cells per image axis G')
    parser.add_argument('--dims', type=int, choices=(2, 3), default=3,
                        help='2D (x, y) or 3D (x, y, depth) heatmap (default 3)')
    parser.add_argument('--grid-z', type=_positive_int, default=None,
                        help='depth cells in 3D (default: --grid)')
    parser.add_argument('--depth-max', type=_positive_float, default=10.0,
                        help='depth in metres mapped to the last depth cell (default 10)')
    parser.add_argument('--binning', choices=('floor', 'round'), default='floor',
                        help="equal-width cells ('floor', default) or the paper's rounding")


def _feature_config(args: argparse.Namespace, width: int, height: int) -> Any:
    from gaze_object_detector.heatmap import FeatureConfig

    return FeatureConfig(dims=args.dims, grid=args.grid, grid_z=args.grid_z,
                         window=args.window, binning=args.binning, width=width,
                         height=height, depth_max=args.depth_max)


# ============================================================ foundation: data & features


def _add_data_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('inspect', help='statistics of a dataset in the native layout')
    p.add_argument('dataset', type=Path)
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.set_defaults(func=_run_inspect)

    p = sub.add_parser('features', help='heatmap windows of a dataset into an .npz file')
    p.add_argument('dataset', type=Path)
    _add_feature_args(p, window_default=None, grid_default=None)
    p.add_argument('--out', type=Path, required=True, help='output .npz file')
    p.add_argument('--sparse', action='store_true',
                   help='store X as CSR arrays (X_data, X_indices, X_indptr) for large grids')
    p.set_defaults(func=_run_features)

    p = sub.add_parser('import', help='import a Pupil Labs export into the native layout')
    p.add_argument('format', choices=('pupil-cloud', 'pupil-core'),
                   help='pupil-cloud: Invisible/Neon export folder; pupil-core: '
                        'gaze_positions.csv of Pupil Player')
    p.add_argument('source', type=Path, help='export folder or gaze_positions.csv')
    p.add_argument('--out', type=Path, required=True, help='dataset folder to add to')
    p.add_argument('--id', dest='recording_id', help='recording id (default: from source)')
    p.add_argument('--subject', help='subject name (default: from source)')
    p.add_argument('--resolution', type=_positive_int, nargs=2, metavar=('W', 'H'),
                   help='scene resolution (default: Invisible 1088x1080 / Neon 1600x1200; '
                        'required for pupil-core)')
    p.add_argument('--world-timestamps', type=Path,
                   help='pupil-core: scene frame timestamps CSV')
    p.add_argument('--min-confidence', type=float, default=0.6,
                   help='pupil-core: samples below this confidence are invalid (0.6)')
    p.add_argument('--boxes', type=Path, help='box annotations CSV to attach')
    p.add_argument('--box-frame-col', default='frame',
                   help="column with the scene frame index ('frame', DarkLabel)")
    p.add_argument('--box-time-col', default=None,
                   help='column with the box time in ns (instead of a frame index)')
    p.add_argument('--box-cols', nargs=4, default=('x1', 'y1', 'x2', 'y2'),
                   metavar=('X1', 'Y1', 'X2', 'Y2'), help='box coordinate columns')
    p.add_argument('--box-xywh', action='store_true',
                   help='the four box columns are x, y, width, height')
    p.add_argument('--box-label-col', default='label', help="label column ('label')")
    p.add_argument('--box-frame-base', type=int, default=0,
                   help='index of the first scene frame in the box CSV (0)')
    p.add_argument('--force', action='store_true', help='replace an existing recording')
    p.set_defaults(func=_run_import)


def _run_inspect(args: argparse.Namespace) -> int:
    from gaze_object_detector.dataset import dataset_stats, format_stats

    stats = dataset_stats(args.dataset)
    print(json.dumps(stats, indent=1) if args.json else format_stats(stats))
    return 0


def _run_features(args: argparse.Namespace) -> int:
    from gaze_object_detector.dataset import write_features

    summary = write_features(args.dataset, args.out, lambda w, h: _feature_config(args, w, h),
                             sparse=args.sparse)
    print(f'features: {summary}')
    return 0


def _run_import(args: argparse.Namespace) -> int:
    from gaze_object_detector import recording as rec

    if args.format == 'pupil-cloud':
        recording = rec.import_pupil_cloud(
            args.source, recording_id=args.recording_id,
            resolution=tuple(args.resolution) if args.resolution else None,
            subject=args.subject)
    else:
        if not args.resolution:
            raise GazeDetectorError('import pupil-core: --resolution W H is required '
                                    '(the scene camera size in pixels)')
        recording = rec.import_pupil_core(
            args.source, tuple(args.resolution), recording_id=args.recording_id,
            subject=args.subject, min_confidence=args.min_confidence,
            world_timestamps=args.world_timestamps)
    if args.boxes:
        box_t, boxes, labels = rec.read_box_annotations(
            args.boxes, recording.frame_t,
            frame_col=None if args.box_time_col else args.box_frame_col,
            time_col=args.box_time_col, coords=args.box_cols, label_col=args.box_label_col,
            frame_base=args.box_frame_base, xywh=args.box_xywh)
        recording = rec.with_boxes(recording, box_t, boxes, labels)
    target = rec.write_recording(recording, args.out, overwrite=args.force)
    print(f'import: {len(recording.gaze_t)} gaze samples, {len(recording.frame_t)} scene '
          f'frames, {len(recording.box_t)} boxes -> {target}')
    return 0


# ============================================================ simulator (simulate.py)


def _add_simulate_commands(sub: argparse._SubParsersAction) -> None:
    pass


# ============================================================ learning (models/bundle/evaluation)


def _add_learning_commands(sub: argparse._SubParsersAction) -> None:
    pass


# ============================================================ node (node.py)


def _add_node_commands(sub: argparse._SubParsersAction) -> None:
    pass


# ============================================================ bags and demo (bag.py, demo.py)


def _add_bag_commands(sub: argparse._SubParsersAction) -> None:
    pass


# ============================================================ benchmarks


def _add_bench_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('bench', help='benchmarks that print figures (ratios against a '
                                     'baseline measured in the same run)')
    bench = p.add_subparsers(dest='bench', metavar='WHAT', required=True)
    b = bench.add_parser('heatmap', help='online update cost vs rebuilding; batch speed')
    b.add_argument('--samples', type=_positive_int, default=20000)
    b.add_argument('--seed', type=int, default=0)
    b.set_defaults(func=_run_bench_heatmap)


def _run_bench_heatmap(args: argparse.Namespace) -> int:
    from gaze_object_detector.dataset import bench_heatmap

    print(bench_heatmap(n_samples=args.samples, seed=args.seed))
    return 0


# ============================================================ entry point


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser (all sub-commands)."""
    parser = argparse.ArgumentParser(
        prog='gaze-object-detector',
        description='Gaze-based object detection (Weber et al., 2022) for ROS 2 Jazzy.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    _add_data_commands(sub)
    _add_simulate_commands(sub)
    _add_learning_commands(sub)
    _add_node_commands(sub)
    _add_bag_commands(sub)
    _add_bench_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # ROS arguments (after --ros-args) go to the node untouched.
    if '--ros-args' in argv:
        cut = argv.index('--ros-args')
        argv, ros_args = argv[:cut], argv[cut:]
    else:
        ros_args = []
    args = build_parser().parse_args(argv)
    args.ros_args = ros_args
    try:
        return int(args.func(args) or 0)
    except GazeDetectorError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == '__main__':
    sys.exit(main())
