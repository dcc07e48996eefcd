"""What every importer module provides, and what an import returns.

An importer is one module in ``data/importers/`` with:

``FORMAT``
    The name after ``gaze-object-detector import`` and ``convert --from`` (e.g. ``'pupil-core'``).
``SUMMARY``
    One line for ``--help``.
``add_arguments(parser)``
    Adds the format's own options to an ``argparse`` parser (the source path and ``--out`` are
    added by the command line; the shared box options by :func:`add_box_arguments` if the format
    takes an external box file). The ros2cli verb-extension pattern.
``load(source, options) -> ImportResult``
    Reads ``source`` (a file or export folder) with ``options`` (the parsed arguments as a dict)
    into native :class:`~gaze_object_detector.data.recording.Recording` objects.

and one line in the table of ``data/importers/__init__.py``. Adding a format is that file plus
that line. :class:`Importer` is that contract as a ``Protocol`` (after rosbags'
``ReaderProtocol``): the table is typed with it, so mypy checks every module against it.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from gaze_object_detector.data.recording import Recording


@dataclasses.dataclass
class ImportResult:
    """Recordings read from one source, and what was left out of them.

    Attributes:
        recordings: The imported recordings, in the native layout's terms.
        dropped: One human-readable line per kind of dropped input, with its count and the
            reason, e.g. ``'12 gaze rows below confidence 0.6: kept as invalid samples'``.
            The command line prints each as a ``warning:`` line.
    """

    recordings: list[Recording]
    dropped: list[str] = dataclasses.field(default_factory=list)


@runtime_checkable
class Importer(Protocol):
    """What an importer module provides (see the module docstring)."""

    FORMAT: str
    SUMMARY: str

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Add the format's own options to ``parser``."""

    def load(self, source: Path, options: dict[str, Any]) -> ImportResult:
        """Read ``source`` with the parsed ``options`` into native recordings."""
