"""The ``bench`` verbs: benchmarks that print figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from gaze_object_detector.cli.args import positive_float, positive_int, split_methods
from gaze_object_detector.core.ranges import DOMAIN_ID, EVAL_RATE_HZ, SEED


def _add_bench_models(bench: argparse._SubParsersAction) -> None:
    b = bench.add_parser('models', help="the paper's resource table: 1000 single predictions "
                                        'and memory per method, grid and dims; scikit-learn '
                                        'vs the lean predict')
    b.add_argument('--quick', action='store_true', help='a subset (grids 10 and 30, 200 '
                                                        'predictions)')
    b.add_argument('--methods', nargs='+', default=None, metavar='METHOD')
    b.add_argument('--grids', type=positive_int, nargs='+', default=None, metavar='G')
    b.add_argument('--dims', type=int, nargs='+', choices=(2, 3), default=[2, 3])
    b.add_argument('--predictions', type=positive_int, default=None)
    b.add_argument('--out', type=Path, default=None, help='also write the table (Markdown, .md)')
    b.add_argument('--force', action='store_true', help='replace an existing --out')
    b.add_argument('--bundles', type=Path, nargs='*', default=None,
                   help='also time these bundles online (default: the shipped 2D and 3D)')
    b.set_defaults(func=_run_bench_models)


def _run_bench_models(args: argparse.Namespace) -> int:
    from gaze_object_detector.resources import default_bundle_path
    from gaze_object_detector._fs import atomic_write_text, check_outputs
    from gaze_object_detector.bench.models import bench_bundles, bench_models

    check_outputs({'--out': (args.out, ('.md',))}, args.bundles or [], args.force)
    clf, reg = split_methods(args.methods)
    grids = args.grids or ([10, 30] if args.quick else [10, 20, 30, 40, 50])
    text = bench_models(clf, reg, grids=grids,
                        dims=args.dims, n_predictions=args.predictions or
                        (200 if args.quick else 1000))
    bundles = args.bundles
    if not bundles:  # absent, or given without paths: the shipped bundles
        bundles = [p for p in (default_bundle_path(2), default_bundle_path(3)) if p.is_file()]
    text += ''.join('\n\n' + line for line in bench_bundles(bundles))
    print(text)
    if args.out:
        atomic_write_text(args.out, text + '\n')
    return 0


def _add_bench_node(bench: argparse._SubParsersAction) -> None:
    b = bench.add_parser(
        'node', help='end-to-end latency, sustained rate and CPU of the detector node vs a '
                     'bare rclpy echo node')
    b.add_argument('--model', type=Path, default=None,
                   help='model bundle (default: the shipped default bundle)')
    b.add_argument('--rates', type=positive_float, nargs='+', default=None, metavar='HZ',
                   help='gaze rates to try (default: 200 500 1000 1500 2000 2500 3000 4000 6000 '
                        '8000, stopping at the first the node does not sustain)')
    b.add_argument('--seconds', type=positive_float, default=3.0,
                   help='seconds per rate (default 3)')
    b.add_argument('--reliable', action='store_true',
                   help="reliable QoS (default: best effort, as the node's default)")
    b.add_argument('--domain-id', type=DOMAIN_ID, default=None,
                   help='ROS domain id (default: derived from the process id)')
    b.add_argument('--depth', type=positive_int, default=10,
                   help='QoS history depth of gaze and answers on both sides (default 10, '
                        "the node's default)")
    b.add_argument('--eval-rate-hz', type=EVAL_RATE_HZ, default=30.0,
                   help='also measure the detector evaluating at this rate of message time '
                        '(default 30, once per scene frame; 0 to skip)')
    b.add_argument('--rounds', type=positive_int, default=1,
                   help='measure every node this many times, interleaved (default 1); the '
                        'summary takes medians')
    b.set_defaults(func=_run_bench_node)


def _run_bench_node(args: argparse.Namespace) -> int:
    from gaze_object_detector.bench.node import run_node_bench

    print(run_node_bench(model_path=args.model, rates=args.rates, seconds=args.seconds,
                         reliable=args.reliable, domain_id=args.domain_id,
                         depth=args.depth, eval_rate_hz=args.eval_rate_hz,
                         rounds=args.rounds))
    return 0


def _add_bench_bag(bench: argparse._SubParsersAction) -> None:
    b = bench.add_parser('bag', help='bag conversion speed (paper-sized dataset) and replay '
                                     'throughput and timing')
    b.add_argument('--recordings', type=positive_int, default=15)
    b.add_argument('--minutes', type=positive_float, default=5.0)
    b.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    b.add_argument('--timing-seconds', type=positive_float, default=10.0,
                   help='length of the rate-1 timing run (default 10 s)')
    b.set_defaults(func=_run_bench_bag)


def _run_bench_bag(args: argparse.Namespace) -> int:
    from gaze_object_detector.bench import bags as bench_bags

    print(bench_bags.bench_bag(recordings=args.recordings, minutes=args.minutes,
                               storage=args.storage, timing_s=args.timing_seconds))
    return 0


def _add_bench_bridge(bench: argparse._SubParsersAction) -> None:
    b = bench.add_parser('bridge', help='Pupil Core bridge: fake Pupil samples -> '
                                        'PointStamped latency and sustained rate, beside a '
                                        'bare ZMQ -> rclpy relay')
    b.add_argument('--seconds', type=positive_float, default=3.0,
                   help='seconds per rate (default 3)')
    b.add_argument('--rates', type=positive_float, nargs='+', default=None, metavar='HZ',
                   help='rates to try (default 200 500 1000 2000 4000, stopping at the first '
                        'with loss)')
    b.add_argument('--domain-id', type=DOMAIN_ID, default=None,
                   help='ROS domain id (default: derived from the process id)')
    b.set_defaults(func=_run_bench_bridge)


def _run_bench_bridge(args: argparse.Namespace) -> int:
    from gaze_object_detector.bench.bridge import run_bridge_bench

    print(run_bridge_bench(rates=args.rates, seconds=args.seconds, domain_id=args.domain_id))
    return 0


def _add_bench_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('bench', help='benchmarks that print figures (ratios against a '
                                     'baseline measured in the same run)')
    bench = p.add_subparsers(dest='bench', metavar='WHAT', required=True)
    b = bench.add_parser('heatmap', help='online update cost vs rebuilding; batch speed')
    b.add_argument('--samples', type=positive_int, default=20000)
    b.add_argument('--seed', type=SEED, default=0)
    b.set_defaults(func=_run_bench_heatmap)
    _add_bench_node(bench)
    _add_bench_models(bench)
    _add_bench_bag(bench)
    _add_bench_bridge(bench)


def _run_bench_heatmap(args: argparse.Namespace) -> int:
    from gaze_object_detector.bench.heatmap import bench_heatmap

    print(bench_heatmap(n_samples=args.samples, seed=args.seed))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this group's verbs to the top-level sub-parsers."""
    _add_bench_commands(sub)
