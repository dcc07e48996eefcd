"""The ``bridge`` verbs: ``bridge pupil-core|neon``."""

from __future__ import annotations

import argparse

#: Verb -> (module under gaze_object_detector.ros.bridges, example ROS arguments).
BRIDGES = {
    'pupil-core': ('pupil_core', '-p host:=127.0.0.1 -p port:=50020 -p image_width:=1280 '
                                 '-p image_height:=720'),
    'neon': ('neon', '-p address:=<Companion IP> -p port:=8080'),
}


def _run_bridge(args: argparse.Namespace) -> int:
    import importlib

    module = importlib.import_module(f'gaze_object_detector.ros.bridges.'
                                     f'{BRIDGES[args.tracker][0]}')
    return int(module.main([f'gaze-object-detector bridge {args.tracker}', *args.ros_args]))


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bridge pupil-core|neon`` to the top-level sub-parsers."""
    p = sub.add_parser('bridge', help='run an eye tracker bridge that publishes gaze '
                                      '(as `ros2 run gaze_object_detector '
                                      'pupil_core_bridge|neon_bridge`)')
    trackers = p.add_subparsers(dest='tracker', metavar='TRACKER', required=True)
    for name, (module, example) in BRIDGES.items():
        b = trackers.add_parser(
            name, help=f'the {name} bridge; ROS arguments follow --ros-args',
            description=f'Run the {name} bridge node ({module}_bridge). Everything after '
                        f'--ros-args goes to ROS, e.g. --ros-args {example} '
                        '-r gaze:=/tracker/gaze')
        b.set_defaults(func=_run_bridge)
