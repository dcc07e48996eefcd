"""The console scripts: a Ctrl-C while the program is still starting ends it quietly.

Importing a verb's modules (rclpy, NumPy, the learning stack) takes a few tenths of a
second; a Ctrl-C in that time used to print a ``KeyboardInterrupt`` traceback from some
import, or an ImportError one (NumPy turns an interrupt inside its C import into "could not
import module datetime"). Each script here imports its real ``main`` with SIGINT only noted,
then ends: the command line with ``interrupted`` and 130 (as
:mod:`~gaze_object_detector.cli.run` does later), a node with 0 (as
:func:`~gaze_object_detector.ros.harness.run_node` does once spinning).
"""

from __future__ import annotations

from collections.abc import Callable
import importlib
import signal
import sys
import threading


def _run(target: str, interrupted: int) -> Callable[[], int]:
    """Return an entry point that imports ``module:function`` and calls it, Ctrl-C guarded."""
    module, _, function = target.partition(':')

    def stop() -> int:
        if interrupted:
            print('interrupted', file=sys.stderr)
        return interrupted

    def entry() -> int:
        try:
            main = _import_uninterrupted(module, function)
            if main is None:
                return stop()
            return int(main() or 0)
        except KeyboardInterrupt:
            return stop()

    entry.__doc__ = f'Console script: ``{target}``, Ctrl-C while starting guarded.'
    return entry


def _import_uninterrupted(module: str, function: str) -> Callable[[], int] | None:
    """Import ``module.function`` with SIGINT noted, not raised; None if one came."""
    if threading.current_thread() is not threading.main_thread():
        return getattr(importlib.import_module(module), function)   # type: ignore[no-any-return]
    noted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(signum))
    try:
        main = getattr(importlib.import_module(module), function)
    finally:
        signal.signal(signal.SIGINT, previous)
    return None if noted else main  # type: ignore[no-any-return]


gaze_object_detector = _run('gaze_object_detector.cli.main:main', 130)
replay = _run('gaze_object_detector.cli.ros:replay_main', 130)
detector = _run('gaze_object_detector.ros.detector_node:main', 0)
lifecycle_detector = _run('gaze_object_detector.ros.lifecycle_detector:main', 0)
pupil_core_bridge = _run('gaze_object_detector.ros.bridges.pupil_core:main', 0)
neon_bridge = _run('gaze_object_detector.ros.bridges.neon:main', 0)
scene_overlay = _run('gaze_object_detector.ros.overlay_node:main', 0)
