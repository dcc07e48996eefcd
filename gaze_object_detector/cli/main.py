"""The ``gaze-object-detector`` command: argparse in, exit code out.

Exit codes and error messages come from :func:`~gaze_object_detector.cli.run.run_command`:
0 success, 1 a :class:`~gaze_object_detector.core.errors.GazeDetectorError` (bad input, printed
as one line ``error: ...``), 2 usage errors (argparse), 130 interrupted.

Each verb group is a module beside this one with a ``register(subparsers)`` function, listed
in :data:`GROUPS`; handlers only parse arguments, call the library and print. Adding a verb
group is one module plus one line in :data:`GROUPS`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys

from gaze_object_detector import __version__
from gaze_object_detector.cli import bench, bridge, data, learn, ros
from gaze_object_detector.cli.args import Parser
from gaze_object_detector.cli.run import run_command

#: The verb groups, in the order ``--help`` lists them.
GROUPS = (data, learn, ros, bridge, bench)

# ============================================================ entry point


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser (all sub-commands)."""
    parser = Parser(
        prog='gaze-object-detector',
        description='Gaze-based object detection (Weber et al., 2022) for ROS 2 Jazzy.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    return run_command(build_parser(), sys.argv[1:] if argv is None else argv)


if __name__ == '__main__':
    sys.exit(main())
