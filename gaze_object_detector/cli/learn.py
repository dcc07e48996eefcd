"""Verbs of the learning layer: ``evaluate``, ``train``, ``adapt``, ``predict``, ``bundle``."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any

from gaze_object_detector.cli.args import (add_feature_args, feature_config,
                                           positive_int, split_methods)
from gaze_object_detector.core.predict.moments import DEPTH_SUMMARIES
from gaze_object_detector.core.ranges import (FOLDS, FOLDS_OR_OFF, JOBS, MEGABYTES, MINUTES,
                                              MINUTES_OR_ZERO, SEED, UNIT, USER_WEIGHT)
from gaze_object_detector.learning.registry import CLASSIFIERS, PRESETS, REGRESSORS


def _weight(text: str) -> int | str:
    """Argparse type of a user weight: ``auto`` or an integer of :data:`USER_WEIGHT`."""
    return 'auto' if text.strip() == 'auto' else int(USER_WEIGHT(text))


def _add_learning_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('evaluate', help="the paper's grid: cross-validated accuracy and box "
                                        'error per window, grid, dims and method')
    p.add_argument('dataset', type=Path, nargs='+',
                   help='dataset folder(s); several are evaluated as one')
    p.add_argument('--methods', nargs='+', default=None, metavar='METHOD',
                   help=f'classifiers {CLASSIFIERS} and regressors {REGRESSORS}; a bare '
                        "name runs as both where it exists, 'clf:NAME' / 'reg:NAME' one "
                        "role (default: the paper's six)")
    p.add_argument('--windows', type=positive_int, nargs='+', default=[100, 200, 300, 400, 500],
                   metavar='T', help='window lengths T in gaze samples (T/200 s)')
    p.add_argument('--grids', type=positive_int, nargs='+',
                   default=[5, 10, 15, 20, 25, 30, 35, 40, 45, 50], metavar='G')
    p.add_argument('--dims', type=int, nargs='+', choices=(2, 3), default=[2, 3])
    p.add_argument('--cv', type=FOLDS, default=5, help='folds, 2 to 100 (default 5)')
    p.add_argument('--group-by', nargs='+', choices=('none', 'recording', 'subject'),
                   default=['none', 'recording'],
                   help="fold schemes: 'none' = random (the paper), 'recording' / "
                        "'subject' = held out (default: none recording)")
    p.add_argument('--preset', choices=PRESETS, default='paper')
    p.add_argument('--stride', type=positive_int, default=1,
                   help='use every k-th window (default 1: one window per scene frame)')
    p.add_argument('--jobs', type=JOBS, default=1,
                   help='parallel tasks (joblib; -1 = all CPUs; default 1)')
    _add_protocol_phases(p)
    _add_label(p, 'window')
    p.add_argument('--train-scenario', metavar='A', default=None,
                   help='scenario shift: with --test-scenario, also train on every recording '
                        "of scenario A (recording.json 'scenario', 'walk' if absent) and test "
                        'on every one of B, and the reverse; the k-fold schemes then run '
                        'within A')
    p.add_argument('--test-scenario', metavar='B', default=None,
                   help='the other scenario of the shift (with --train-scenario)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='run the tasks on Dask instead: tcp://HOST:PORT (a running '
                        "'dask scheduler') or local:N (N worker processes here); needs "
                        "pip install '.[cluster]'")
    p.add_argument('--out', type=Path, required=True, help='output folder (resumable)')
    p.add_argument('--no-progress', action='store_true')
    p.set_defaults(func=_run_evaluate)
    _add_train_predict_bundle(sub)


def _depth_models(text: str) -> list[str]:
    from gaze_object_detector.core.errors import GazeDetectorError
    from gaze_object_detector.data.simulate.depth import check_depth_model

    names = [n.strip() for n in text.split(',')]
    try:
        return [check_depth_model(n) for n in names]
    except GazeDetectorError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


#: Methods whose parameters include the window summary's (``depth``, ``exclude``).
SUMMARY_METHODS = ('moments', 'events_moments', 'events')


def _summary_params(args: argparse.Namespace) -> tuple[dict[str, Any] | None,
                                                       dict[str, Any] | None]:
    """Return the classifier's and regressor's parameters of the summary options."""
    from gaze_object_detector.core.errors import ModelError
    from gaze_object_detector.learning.methods import method_params

    out: list[dict[str, Any] | None] = []
    for role, method in (('classifier', args.classifier), ('regressor', args.regressor)):
        wanted = args.depth_summary or (args.position_free and role == 'classifier')
        if not wanted:
            out.append(None)
            continue
        if method not in SUMMARY_METHODS:
            raise ModelError(f'--depth-summary / --position-free: the {role} {method!r} has '
                             f'no window summary; use one of {", ".join(SUMMARY_METHODS)}')
        params: dict[str, Any] = {}
        if args.depth_summary:
            params['depth'] = args.depth_summary
        if args.position_free and role == 'classifier':
            base = method_params(method, role, args.preset).get('exclude', [])
            params['exclude'] = list(base) + ['mean_x', 'mean_y']
        out.append(params)
    return out[0], out[1]


def _add_train_predict_bundle(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('train', help='train a classifier and a regressor into a model bundle')
    p.add_argument('dataset', type=Path, nargs='+',
                   help='dataset folder(s); a bundle is trained on all of them')
    p.add_argument('--classifier', choices=CLASSIFIERS, default='tree')
    p.add_argument('--regressor', choices=REGRESSORS, default='tree')
    p.add_argument('--preset', choices=PRESETS, default='paper')
    add_feature_args(p)
    p.add_argument('--cv', type=FOLDS_OR_OFF, default=0,
                   help='also store k-fold CV figures (random and by recording), 2 to 100 '
                        'folds; 0 = none (default 0)')
    p.add_argument('--seed', type=SEED, default=0, help='random state, 0 to 2**32-1 (default 0)')
    p.add_argument('--stride', type=positive_int, default=1,
                   help='train on every k-th window (default 1)')
    _add_protocol_phases(p)
    _add_label(p, 'frame')
    _add_depth_options(p)
    p.add_argument('--out', type=Path, required=True, help='bundle file (.npz)')
    p.add_argument('--force', action='store_true',
                   help='replace an existing bundle (and its .sha256)')
    p.set_defaults(func=_run_train)

    p = sub.add_parser('predict', help='score a bundle on a dataset: one CSV row per window')
    p.add_argument('bundle', type=Path)
    p.add_argument('dataset', type=Path)
    p.add_argument('--out', type=Path, required=True, help='CSV file')
    p.add_argument('--force', action='store_true', help='replace an existing CSV file')
    p.add_argument('--threshold', type=UNIT, default=None,
                   help="detected = score > THRESHOLD, in [0, 1] (default: the bundle's operating "
                        "threshold, else the classifier's own rule)")
    p.add_argument('--allow-resolution-mismatch', action='store_true',
                   help="accept recordings at another resolution than the bundle's: their "
                        'gaze is binned relative to their own size (warns once)')
    p.add_argument('--fallback-bundle', default='', metavar='PATH',
                   help="with a 3D bundle: the 2D bundle that answers while a recording's "
                        'gaze has no usable depth (none, or constant), as the node does; '
                        "default: the shipped 2D bundle of the bundle's camera; 'none': no "
                        'fallback')
    _add_max_bundle_mb(p)
    p.set_defaults(func=_run_predict)

    _add_adapt(sub)
    _add_learning_curve(sub)

    p = sub.add_parser('bundle', help='describe and verify model bundles')
    p.add_argument('bundle', type=Path, nargs='*',
                   help='bundle files (default: the shipped 3D bundle)')
    p.add_argument('--write-checksum', action='store_true',
                   help='check that BUNDLE loads, then write BUNDLE.sha256 beside it (for a '
                        'bundle you trust that came without one)')
    p.add_argument('--card', action='store_true',
                   help="print the model card's score table from the bundles' --cv figures")
    p.add_argument('--probe', action='store_true',
                   help='run the fixation / scan probe (no DDS) and print its table')
    _add_max_bundle_mb(p)
    p.set_defaults(func=_run_bundle)


def _add_depth_options(p: argparse.ArgumentParser) -> None:
    p.add_argument('--depth-model', type=_depth_models, default=None, metavar='NAME[,NAME]',
                   help="redraw each recording's depth with the named simulator depth "
                        'model(s) before windowing (clean, vergence, constant, none, '
                        'lognormal:SD); a list trains on one copy per model')
    p.add_argument('--depth-summary', choices=DEPTH_SUMMARIES, default=None,
                   help='moments-family methods: the depth features of the window summary '
                        "(default: the preset's)")
    p.add_argument('--position-free', action='store_true',
                   help='moments-family classifier: leave out where in the image the window '
                        'lies (mean_x, mean_y)')
    p.add_argument('--depth-stats', choices=('raw', 'robust'), default='raw',
                   help="3D event methods: the event columns' depth statistics of the exact "
                        'samples: raw (mean, sd, range, newest; default) or robust (those, '
                        'then median and IQR of ln z, the share near the median, the slope)')


def _train_config(args: argparse.Namespace, width: int, height: int) -> Any:
    """Return ``train``'s feature config; ``--depth-stats robust`` sets its events config."""
    import dataclasses

    from gaze_object_detector.core.errors import ModelError
    from gaze_object_detector.core.events import EventConfig
    from gaze_object_detector.learning.registry import EVENT_METHODS

    config = feature_config(args, width, height)
    if args.depth_stats == 'raw':
        return config
    if config.dims != 3 or args.classifier not in EVENT_METHODS:
        raise ModelError('--depth-stats robust: needs --dims 3 and an event classifier '
                         f'({", ".join(EVENT_METHODS)})')
    return dataclasses.replace(config, events=dataclasses.replace(
        EventConfig.for_camera(width, height), depth_stats='robust'))


def _add_adapt(sub: argparse._SubParsersAction) -> None:
    from gaze_object_detector.learning.adapt import DEFAULT_FOLDS, DEFAULT_WEIGHT

    p = sub.add_parser('adapt', help="retrain a bundle's recipe on its prior data plus your "
                                     'labelled recordings; threshold and flag filter chosen '
                                     'on yours')
    p.add_argument('bundle', type=Path, help='the bundle to adapt (.npz)')
    p.add_argument('dataset', type=Path, nargs='+',
                   help='your labelled dataset folder(s) (native layout, e.g. from import)')
    p.add_argument('--out', type=Path, required=True, help='the adapted bundle (.npz)')
    p.add_argument('--weight', type=_weight, default=DEFAULT_WEIGHT,
                   help='each of your windows counts this many prior windows (a sample '
                        f'weight, {USER_WEIGHT.describe()}), or auto: the best of 1, 3, 10, '
                        "30, 100 and 'user only' on your held-out folds (default "
                        f'{DEFAULT_WEIGHT})')
    p.add_argument('--folds', type=FOLDS, default=DEFAULT_FOLDS,
                   help='folds on your data: by recording, or blocked in time with one '
                        f'recording, 2 to 100 (default {DEFAULT_FOLDS})')
    p.add_argument('--dims', choices=('auto', '2', '3'), default='auto',
                   help='auto (default): a 3D bundle on recordings whose depth is missing '
                        'or constant is swapped for the shipped 2D bundle of its camera; 2: '
                        'swap always; 3: keep the 3D bundle')
    p.add_argument('--prior', type=Path, nargs='+', default=None, metavar='DATASET',
                   help="the bundle's training datasets (default: re-simulated from what "
                        'the bundle stores)')
    p.add_argument('--prior-cache', type=Path, default=None, metavar='DIR',
                   help="keep the prior's windows in DIR and reuse them next time")
    p.add_argument('--jobs', type=JOBS, default=1,
                   help='processes that re-simulate the prior and fit (joblib; -1 = all; '
                        'default 1)')
    p.add_argument('--force', action='store_true',
                   help='replace an existing --out (and its .sha256)')
    p.add_argument('--no-progress', action='store_true')
    p.set_defaults(func=_run_adapt)


def _add_learning_curve(sub: argparse._SubParsersAction) -> None:
    from gaze_object_detector.data.simulate.scenarios import SCENARIOS
    from gaze_object_detector.learning.adapt import DEFAULT_FOLDS
    from gaze_object_detector.learning.curve import CurveSizes

    d = CurveSizes()
    p = sub.add_parser('learning-curve',
                       help='frame AUC on an unseen simulated scenario after adapt with 0, 1, '
                            "2, 5 minutes of it, for a bundle's recipe (table and figure)")
    p.add_argument('bundle', type=Path, help='the bundle whose recipe is measured')
    p.add_argument('--source', choices=list(SCENARIOS), default='walk',
                   help='the scenario the one-scenario bundle is trained on (walk)')
    p.add_argument('--target', choices=list(SCENARIOS), default='tabletop',
                   help='the unseen scenario adapted to and tested on (tabletop)')
    p.add_argument('--minutes', type=MINUTES_OR_ZERO, nargs='+', default=[0, 1, 2, 5])
    p.add_argument('--weights', type=_weight, nargs='+', default=None,
                   help=f'user weights to compare ({USER_WEIGHT.describe()}, or auto; '
                        'default: adapt --weight default)')
    p.add_argument('--repeats', type=positive_int, default=d.repeats,
                   help=f'adaptation recordings per length (new subjects; {d.repeats})')
    p.add_argument('--source-recordings', type=positive_int, default=d.source_recordings)
    p.add_argument('--source-minutes', type=MINUTES, default=d.source_minutes)
    p.add_argument('--test-recordings', type=positive_int, default=d.test_recordings)
    p.add_argument('--test-minutes', type=MINUTES, default=d.test_minutes)
    p.add_argument('--folds', type=FOLDS, default=DEFAULT_FOLDS,
                   help=f'adapt --folds, 2 to 100 ({DEFAULT_FOLDS})')
    p.add_argument('--jobs', type=JOBS, default=1, help='simulation processes (joblib)')
    p.add_argument('--out', type=Path, required=True, help='figure (.png)')
    p.add_argument('--json', type=Path, default=None,
                   help='also write every row as JSON (.json)')
    p.add_argument('--force', action='store_true',
                   help='replace an existing --out / --json (never a FIFO or a device)')
    p.add_argument('--no-progress', action='store_true')
    p.set_defaults(func=_run_learning_curve)


def _add_protocol_phases(p: argparse.ArgumentParser) -> None:
    from gaze_object_detector.core.labels import PROTOCOL_PHASES

    p.add_argument('--protocol-phases', choices=PROTOCOL_PHASES, default='drop',
                   help="'drop' (default) windows that overlap a protocol phase "
                        "(recording.json 'protocol': calibration, validation), which no "
                        "deployment sees, or 'keep' them")


def _add_label(p: argparse.ArgumentParser, default: str) -> None:
    from gaze_object_detector.core.labels import TARGET_LABELS

    p.add_argument('--label', choices=TARGET_LABELS, default=default,
                   help="what the classifier learns: 'window' (the paper's label: an "
                        "annotated frame anywhere in the window) or 'frame' (the newest "
                        "frame's box flag: what the node answers, 'looking at an object "
                        f"now') (default {default}); figures are given against both")


def _add_max_bundle_mb(p: argparse.ArgumentParser) -> None:
    from gaze_object_detector.core.bundle import DEFAULT_MAX_BYTES

    p.add_argument('--max-bundle-mb', type=MEGABYTES, default=DEFAULT_MAX_BYTES / 1e6,
                   metavar='MB', help='refuse bundles whose arrays take more than this many '
                                      f'MB decompressed (default {DEFAULT_MAX_BYTES / 1e6:g})')


def _run_evaluate(args: argparse.Namespace) -> int:
    from gaze_object_detector.core.errors import ModelError
    from gaze_object_detector.learning.evaluation import evaluate, GridOptions

    if (args.train_scenario is None) != (args.test_scenario is None) \
            or (args.train_scenario is not None and args.train_scenario == args.test_scenario):
        raise ModelError('evaluate: give --train-scenario A and --test-scenario B together, '
                         'with A != B')
    options = GridOptions(args.protocol_phases, args.train_scenario, args.test_scenario,
                          args.label)
    clf, reg = split_methods(args.methods)
    print('windows: ' + ', '.join(f'T={w} samples = {w / 200:g} s' for w in args.windows))
    summary = evaluate(args.dataset, args.out, clf, reg, args.windows, args.grids, args.dims,
                       args.group_by, cv=args.cv, preset=args.preset, jobs=args.jobs,
                       stride=args.stride, progress=not args.no_progress, options=options,
                       scheduler=args.scheduler)
    print(f"evaluate: {summary['computed']} tasks computed, {summary['skipped']} resumed; "
          + ', '.join(str(f) for f in summary['files']))
    print((args.out / 'tables.md').read_text())
    return _report_failures(summary['failed'], args.out)


def _report_failures(failed: dict[str, str], out: Path) -> int:
    """Print the tasks that failed on Dask (a few of them) and return the exit code."""
    if not failed:
        return 0
    for name, error in list(failed.items())[:5]:
        print(f'  {name}: {error}', file=sys.stderr)
    print(f'error: {len(failed)} tasks failed (marked n/a in the tables; errors in '
          f"{out / 'errors'}); run evaluate again to retry them", file=sys.stderr)
    return 1


def _run_train(args: argparse.Namespace) -> int:
    from gaze_object_detector.learning.training import train_bundle

    bundle = train_bundle(args.dataset, lambda w, h: _train_config(args, w, h),
                          args.classifier, args.regressor, args.preset, args.out,
                          cv=args.cv, seed=args.seed, stride=args.stride,
                          command=_train_command(args), protocol_phases=args.protocol_phases,
                          force=args.force, label=args.label, depth_models=args.depth_model,
                          params=_summary_params(args))
    print(bundle.describe())
    return 0


def _train_command(args: argparse.Namespace) -> str:
    datasets = ' '.join(str(d) for d in args.dataset)
    parts = [f'gaze-object-detector train {datasets}', f'--classifier {args.classifier}',
             f'--regressor {args.regressor}', f'--preset {args.preset}',
             f'--window {args.window}', f'--grid {args.grid}', f'--dims {args.dims}',
             f'--binning {args.binning}', f'--depth-max {args.depth_max:g}',
             f'--stride {args.stride}', f'--cv {args.cv}', f'--seed {args.seed}',
             f'--protocol-phases {args.protocol_phases}', f'--label {args.label}',
             f'--out {args.out}']
    if args.grid_z:
        parts.insert(-1, f'--grid-z {args.grid_z}')
    if args.depth_model:
        parts.insert(-1, f'--depth-model {",".join(args.depth_model)}')
    if args.depth_summary:
        parts.insert(-1, f'--depth-summary {args.depth_summary}')
    if args.position_free:
        parts.insert(-1, '--position-free')
    if args.depth_stats != 'raw':
        parts.insert(-1, f'--depth-stats {args.depth_stats}')
    return ' '.join(parts)


def _run_adapt(args: argparse.Namespace) -> int:
    from gaze_object_detector.learning.adapt import adapt_bundle, summary

    command = ' '.join(['gaze-object-detector adapt', str(args.bundle),
                        *(str(d) for d in args.dataset), f'--weight {args.weight}',
                        f'--folds {args.folds}', f'--dims {args.dims}',
                        *([f'--prior {" ".join(str(d) for d in args.prior)}']
                          if args.prior else []), f'--out {args.out}'])
    bundle, report = adapt_bundle(args.bundle, args.dataset, args.out, args.weight,
                                  args.folds, args.prior, args.prior_cache, args.force,
                                  not args.no_progress, command, args.jobs, args.dims)
    print(summary(report))
    print(f'adapt: wrote {args.out}')
    print(bundle.describe())
    return 0


def _run_learning_curve(args: argparse.Namespace) -> int:
    import json

    from gaze_object_detector._fs import atomic_files, check_outputs
    from gaze_object_detector.learning.adapt import DEFAULT_WEIGHT
    from gaze_object_detector.learning.curve import (curve_table, CurveSizes, learning_curve,
                                                     plot_curve)

    outputs = [path for path in (args.out, args.json) if path is not None]
    check_outputs({'--out': (args.out, ('.png',)), '--json': (args.json, ('.json',))},
                  [args.bundle], args.force)
    sizes = CurveSizes(args.source_recordings, args.source_minutes, CurveSizes().subjects,
                       args.test_recordings, args.test_minutes, args.repeats)
    rows = learning_curve(args.bundle, args.source, args.target, args.minutes,
                          args.weights or [DEFAULT_WEIGHT], sizes, args.folds, args.jobs,
                          not args.no_progress)
    title = (f'{args.bundle.name} recipe trained on simulated {args.source} '
             f'({sizes.source_recordings} x {sizes.source_minutes:g} min), adapted to and '
             f'tested on {args.target}\n({sizes.test_recordings} held-out recordings x '
             f'{sizes.test_minutes:g} min; {sizes.repeats} adaptation recordings per length)')
    print(title.replace('\n', ' '))
    print(curve_table(rows))
    with atomic_files(outputs) as handles:   # both or neither
        plot_curve(rows, handles[0], title)
        if args.json is not None:
            handles[1].write(json.dumps(rows, indent=1).encode())
    print('learning-curve: wrote ' + ', '.join(str(p) for p in outputs))
    return 0


def _run_predict(args: argparse.Namespace) -> int:
    from gaze_object_detector.learning.scoring import summary_lines
    from gaze_object_detector.learning.training import predict_csv

    pred = predict_csv(args.bundle, args.dataset, args.out,
                       max_bytes=round(args.max_bundle_mb * 1e6), force=args.force,
                       threshold=args.threshold,
                       allow_resolution_mismatch=args.allow_resolution_mismatch,
                       warn=lambda line: print(f'warning: {line}', file=sys.stderr),
                       fallback=args.fallback_bundle)
    print(f'predict: {len(pred)} windows -> {args.out}')
    print('\n'.join(summary_lines(pred)))
    return 0


def _run_bundle(args: argparse.Namespace) -> int:
    from gaze_object_detector.core.bundle import load_bundle, write_checksum
    from gaze_object_detector.core.errors import BundleError
    from gaze_object_detector.resources import default_bundle_path

    max_bytes = round(args.max_bundle_mb * 1e6)
    if args.write_checksum:
        if not args.bundle:
            raise BundleError('bundle --write-checksum: give the bundle file')
        for path in args.bundle:
            print(f'wrote {write_checksum(path, max_bytes)}')
    bundles = {p: load_bundle(p, max_bytes=max_bytes)
               for p in args.bundle or [default_bundle_path(3)]}
    if args.card or args.probe:
        from gaze_object_detector.learning import bundle_report

        tables = [bundle_report.card] * args.card + [bundle_report.probe_table] * args.probe
        print('\n\n'.join(table(bundles) for table in tables))
    else:
        print('\n\n'.join(b.describe() for b in bundles.values()))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this group's verbs to the top-level sub-parsers."""
    _add_learning_commands(sub)
