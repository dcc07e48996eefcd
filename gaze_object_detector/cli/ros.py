"""Verbs that run ROS: ``detector``, ``overlay``, ``convert``, ``replay``, ``demo``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys

from gaze_object_detector.cli.args import positive_float, positive_int
from gaze_object_detector.cli.run import run_command
from gaze_object_detector.core.ranges import DOMAIN_ID, EVAL_RATE_HZ


def _add_node_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        'detector', help='run the ROS 2 detector node (as `ros2 run gaze_object_detector '
                         'detector`); ROS arguments follow --ros-args',
        description='Run the detector node. Everything after --ros-args goes to ROS, e.g. '
                    '--ros-args -p model_path:=my_bundle.npz -r gaze:=/tracker/gaze '
                    '--params-file config/detector.yaml')
    p.set_defaults(func=_run_detector)
    p = sub.add_parser(
        'overlay', help='run the scene overlay node (as `ros2 run gaze_object_detector '
                        'scene_overlay`): scene video with gaze and detections drawn',
        description='Run the scene_overlay node: it draws gaze, box, flag and score on '
                    'scene_image(/compressed) and publishes scene_overlay(/compressed). '
                    'Everything after --ros-args goes to ROS, e.g. --ros-args -r '
                    'gaze:=/tracker/gaze -p trail_s:=1.0')
    p.set_defaults(func=_run_overlay)


def _run_detector(args: argparse.Namespace) -> int:
    from gaze_object_detector.ros.detector_node import main as node_main

    return node_main(['gaze-object-detector', *args.ros_args])


def _run_overlay(args: argparse.Namespace) -> int:
    from gaze_object_detector.ros.overlay_node import main as overlay_main

    return overlay_main(['gaze-object-detector overlay', *args.ros_args])


REPLAY_HELP = 'publish a bag with its recorded timing and QoS (no rosbag2 needed)'


def _add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', type=Path, help='rosbag2 bag folder (mcap or sqlite3)')
    p.add_argument('--rate', type=_replay_rate, default=1.0,
                   help='speed factor (default 1; 0 = as fast as possible; else 0.001 to '
                        '1e6)')
    p.add_argument('--loop', action='store_true', help='replay again and again until Ctrl-C')
    p.add_argument('--clock', action='store_true',
                   help='publish /clock with the bag time (for use_sim_time)')
    p.add_argument('--start', type=_start_seconds, default=0.0, metavar='S',
                   help='skip the first S seconds of the bag')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    p.add_argument('--wait-for', type=_count, default=1, metavar='SUBSCRIBERS',
                   help="wait for this many subscribers on the gaze topic (the bag's "
                        'PointStamped topics, e.g. /gaze) before publishing (default 1: the '
                        'detector; 0 = do not wait)')
    p.add_argument('--wait-timeout', type=_seconds, default=10.0, metavar='S',
                   help='stop waiting after S seconds, with a warning (default 10)')
    p.add_argument('--delay', type=_seconds, default=None, metavar='D',
                   help='deprecated: the same as --wait-timeout D (D 0: --wait-for 0)')
    p.add_argument('--depth', type=positive_int, default=None, metavar='N',
                   help='publisher history depth instead of the recorded one (deeper lets '
                        'slow reliable subscribers keep up; with --rate 0 the default is '
                        'the largest topic of the bag)')
    p.add_argument('--max-gap', type=_max_gap, default=None, metavar='S',
                   help='a gap of more than S seconds of bag time between two messages is '
                        'skipped, with a warning (default 60)')
    p.add_argument('--ack-timeout', type=_seconds, default=None, metavar='S',
                   help='longest wait for reliable subscribers to acknowledge (default 10); '
                        'then replay goes on with a warning')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.add_argument('--scene-video', action='store_true',
                   help='also publish a synthetic scene (the ground-truth box on grey) on '
                        'scene_image/compressed, for the scene_overlay node')
    p.set_defaults(func=_run_replay)


def _number(text: str, low: float, high: float, allowed: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f'{text!r} is outside {allowed}')
    return value


def _replay_rate(text: str) -> float:
    from gaze_object_detector.ros.bag_player import MAX_RATE, MIN_RATE

    value = _number(text, 0.0, MAX_RATE, f'0 (as fast as possible) or [{MIN_RATE:g}, '
                                         f'{MAX_RATE:g}]')
    if 0 < value < MIN_RATE:
        raise argparse.ArgumentTypeError(f'{text!r} is outside 0 (as fast as possible) or '
                                         f'[{MIN_RATE:g}, {MAX_RATE:g}]')
    return value


def _start_seconds(text: str) -> float:
    return _number(text, 0.0, float(2**31), '[0, 2^31] seconds')


def _max_gap(text: str) -> float:
    from gaze_object_detector.ros.replay_pacing import MAX_MAX_GAP_S, MIN_MAX_GAP_S

    return _number(text, MIN_MAX_GAP_S, MAX_MAX_GAP_S,
                   f'[{MIN_MAX_GAP_S:g}, {MAX_MAX_GAP_S:g}] seconds')


def _seconds(text: str) -> float:
    return _number(text, 0.0, 86400.0, '[0, 86400] seconds')


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer >= 0')
    return value


def _add_bag_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser('convert', help='recordings into rosbag2 bags, one per recording '
                                       '(or bags back into the native layout)')
    p.add_argument('source', type=Path,
                   help='dataset folder (native layout); with --from FORMAT a source of '
                        'that import format; with --from bag a bag or a folder of bags')
    p.add_argument('--out', type=Path, required=True,
                   help='folder that receives the bags (OUT/<recording_id>/); with --from '
                        'bag the dataset folder')
    from gaze_object_detector.data.importers import IMPORTERS

    p.add_argument('--from', dest='source_format', choices=('native', *IMPORTERS, 'bag'),
                   default='native', help='what SOURCE is (default: native; an importer '
                                          "format reads SOURCE with that format's defaults)")
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                   help='rosbag2 storage plugin (default mcap)')
    p.add_argument('--recordings', nargs='+', metavar='ID', help='only these recordings')
    p.add_argument('--force', action='store_true', help='replace existing bags/recordings')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.set_defaults(func=_run_convert)

    p = sub.add_parser('replay', help=REPLAY_HELP)
    _add_replay_arguments(p)

    p = sub.add_parser('demo', help='replay the sample bag into the detector node and '
                                    'score what it publishes against the ground truth')
    p.add_argument('--bag', type=Path, nargs='+',
                   help='bag folder(s) or folder(s) of bags (default: the shipped sample)')
    p.add_argument('--model', type=Path,
                   help="model bundle (default: the node's, the shipped bundle of the bags' "
                        'camera: 2D for Pupil Invisible, 3D for Neon and Pupil Core)')
    p.add_argument('--fallback-bundle', metavar='PATH', default=None,
                   help="with a 3D bundle: the node's fallback_model_path, the 2D bundle "
                        'that answers while the gaze has no usable depth (default: the shipped '
                        "2D bundle of the camera; 'none': no fallback)")
    p.add_argument('--rate', type=positive_float, default=10.0,
                   help='replay speed factor (default 10; lower it if the latency grows '
                        'because the node cannot keep up)')
    p.add_argument('--eval-rate', type=EVAL_RATE_HZ, default=30.0, metavar='HZ',
                   help="the node's eval_rate_hz (default 30: once per scene frame; "
                        '0 = every gaze sample)')
    p.add_argument('--domain-id', type=DOMAIN_ID, default=None,
                   help='ROS domain id (default: a free one derived from the process id)')
    p.add_argument('--plot', type=Path, metavar='FILE.png',
                   help='plot detections and box centres against the ground truth')
    p.add_argument('--json', type=Path, metavar='FILE.json',
                   help='also write the summary and per-frame lists as JSON')
    p.add_argument('--overlay', type=Path, metavar='FILE.gif|FILE.mp4|FILE.png',
                   help='draw the first 10 s of the first bag: gaze, the published box, flag '
                        'and score on a synthetic scene (the ground-truth box on grey); '
                        '.png: the first frame showing all of them')
    p.add_argument('--force', action='store_true',
                   help='replace an existing --plot / --json / --overlay (never a FIFO or a '
                        'device)')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.set_defaults(func=_run_demo)


def _run_convert(args: argparse.Namespace) -> int:
    from gaze_object_detector._fs import check_output
    from gaze_object_detector.bags import format as bag

    # Existing bags/recordings inside OUT are checked one by one (--force); OUT itself must
    # not be, contain or lie inside SOURCE, even with --force (issue 10 item 2).
    check_output(args.out, [args.source], force=True)
    if args.source_format == 'bag':
        paths = bag.bags_to_dataset(args.source, args.out, force=args.force)
        print(f'convert: {len(paths)} recording(s) -> {args.out}')
        return 0
    if args.source_format != 'native':
        from gaze_object_detector.data.importers import IMPORTERS, option_defaults

        importer = IMPORTERS[args.source_format]
        result = importer.load(args.source, option_defaults(importer))
        for line in result.dropped:
            print(f'warning: {line}', file=sys.stderr)
        paths = bag.convert_recordings(result.recordings, args.out,
                                       storage=args.storage, force=args.force,
                                       progress=not args.quiet)
    else:
        paths = bag.convert_dataset(args.source, args.out, storage=args.storage,
                                    recordings=args.recordings, force=args.force,
                                    progress=not args.quiet)
    for path in paths:
        print(f'convert: {path}')
    return 0


def _run_replay(args: argparse.Namespace) -> int:
    from gaze_object_detector.ros import bag_player

    wait_for, timeout = args.wait_for, args.wait_timeout
    if args.delay is not None:
        print('warning: replay: --delay is deprecated; use --wait-timeout (it waits for '
              'subscribers on the gaze topic only)', file=sys.stderr)
        wait_for, timeout = (wait_for if args.delay > 0 else 0), args.delay
    pacing = {name: value for name, value in (('max_gap_s', args.max_gap),
                                              ('ack_timeout_s', args.ack_timeout))
              if value is not None}
    stats = bag_player.replay(args.bag, rate=args.rate, loop=args.loop, clock=args.clock,
                              start_s=args.start, topics=args.topics, wait_for=wait_for,
                              wait_timeout_s=timeout, progress=not args.quiet,
                              ros_args=args.ros_args, depth=args.depth,
                              scene_video=args.scene_video, **pacing)
    print(stats.summary())
    line = stats.pacing_line(args.rate)
    if line is not None:
        print(line)
    return 130 if stats.interrupted else 0


def _run_demo(args: argparse.Namespace) -> int:
    from gaze_object_detector._fs import atomic_files, check_outputs
    from gaze_object_detector.ros import demo
    from gaze_object_detector.ros.demo_overlay import (check_overlay_path, SUFFIXES,
                                                       write_overlay)

    # Every output is checked now, not after the run, and written together or not at all.
    given = {'--plot': args.plot, '--json': args.json, '--overlay': args.overlay}
    check_outputs({'--plot': (args.plot, ('.png',)), '--json': (args.json, ('.json',)),
                   '--overlay': (args.overlay, SUFFIXES)},
                  [*(args.bag or []), *([args.model] if args.model else [])], args.force)
    if args.overlay:
        check_overlay_path(args.overlay)   # PyAV for an MP4, Pillow
    result = demo.run_demo(bags=args.bag, model=args.model, rate=args.rate,
                           eval_rate_hz=args.eval_rate, domain_id=args.domain_id,
                           progress=not args.quiet,
                           node_params=None if args.fallback_bundle is None else {
                               'fallback_model_path': args.fallback_bundle})
    print(result.summary())
    writers = {'--plot': demo.plot_result, '--json': demo.write_json,
               '--overlay': write_overlay}
    chosen = [(option, path) for option, path in given.items() if path is not None]
    with atomic_files([path for _, path in chosen]) as handles:
        for (option, path), fh in zip(chosen, handles):
            writers[option](result, path, out=fh)   # type: ignore[operator]
    for option, path in chosen:
        print(f'{option[2:]}: {path}')
    return 0


def replay_main(args: Sequence[str] | None = None) -> None:
    """Console script ``replay`` (``ros2 run gaze_object_detector replay BAG ...``)."""
    parser = argparse.ArgumentParser(prog='replay', description=REPLAY_HELP)
    _add_replay_arguments(parser)
    sys.exit(run_command(parser, sys.argv[1:] if args is None else args))


def register(sub: argparse._SubParsersAction) -> None:
    """Add this group's verbs to the top-level sub-parsers."""
    _add_node_commands(sub)
    _add_bag_commands(sub)
