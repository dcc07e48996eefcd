"""Running a parsed command: the one place errors become messages and exit codes.

0 success, 1 a :class:`~gaze_object_detector.core.errors.GazeDetectorError` (bad input) or an
``OSError`` (disk full, read-only folder, ...), printed as one line ``error: ...``; 2 usage
errors (argparse); 130 interrupted. ``--ros-args`` and everything after it go to the ROS node
untouched (``args.ros_args``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import errno
import os
import sys
from typing import TextIO
import warnings

from gaze_object_detector.core.errors import GazeDetectorError


def describe_os_error(err: OSError) -> str:
    """One line for an operating-system error: the path(s), the reason, and a hint."""
    where = ' -> '.join(str(f) for f in (err.filename, err.filename2) if f is not None)
    reason = err.strerror or str(err)
    if err.errno == errno.EEXIST and err.filename and os.path.isfile(err.filename):
        reason = 'is a file, where a folder is needed (choose another output path)'
    elif err.errno == errno.ENOTDIR:
        reason = 'a part of this path is a file, not a folder (choose another output path)'

    hint = {errno.ENOSPC: ' (the disk is full: free space or write elsewhere)',
            errno.EROFS: ' (read-only file system: write elsewhere)',
            errno.EACCES: ' (no permission: write elsewhere)',
            errno.EFBIG: ' (file size limit reached)'}.get(err.errno or 0, '')
    return f'{where}: {reason}{hint}' if where else f'{reason}{hint}'


def run_command(parser: argparse.ArgumentParser, argv: Sequence[str]) -> int:
    """Parse ``argv`` with ``parser``, run ``args.func(args)`` and return the exit code."""
    argv = list(argv)
    if '--ros-args' in argv:
        cut = argv.index('--ros-args')
        argv, ros_args = argv[:cut], argv[cut:]
    else:
        ros_args = []
    args = parser.parse_args(argv)
    args.ros_args = ros_args
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            # A library's deprecation is for its developers, not a user's run (Python's own
            # default outside __main__; test runners turn it on).
            warnings.simplefilter('ignore', DeprecationWarning)
            warnings.simplefilter('ignore', PendingDeprecationWarning)
            return int(args.func(args) or 0)
    except GazeDetectorError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    except BrokenPipeError:  # `... | head`: the reader left; not an error (before OSError)
        _silence_stdout()
        return 0
    except OSError as err:  # a full disk, a read-only or vanished folder: the OS says where
        print(f'error: {describe_os_error(err)}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str,
                      lineno: int, file: TextIO | None = None, line: str | None = None) -> None:
    """Print a Python warning (e.g. NumPy's RuntimeWarning) as one ``warning:`` line."""
    text = str(message).splitlines()[0] if str(message) else ''
    print(f'warning: {category.__name__}: {text}', file=sys.stderr)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the exit's flush of a closed pipe stays silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (captured in tests): nothing to flush
        pass
