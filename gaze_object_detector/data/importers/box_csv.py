"""External box annotations (a CSV per recording) attached to an imported recording.

Shared by the importers whose source has no boxes of its own: :func:`add_box_arguments` adds
the ``--boxes ...`` options, :func:`attach_boxes` reads the file they name. Columns are
configurable (DarkLabel's ``frame,label,id,x1,y1,x2,y2`` by default). Rules:

- each box is located by a scene frame index (``--box-frame-col``, counted from
  ``--box-frame-base``; out of range is an error) or a time in ns (``--box-time-col``: the box
  goes to the nearest scene frame within half a frame period; farther boxes are dropped and
  counted);
- the looked-at object is one per frame: of several boxes on one frame the first is kept,
  the others are dropped and counted;
- coordinates follow :func:`~gaze_object_detector.data.recording.box_problem` (an error at
  the line of the first bad box).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import dataclasses
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import FRAME_BASE
from gaze_object_detector.data.readers import CsvTable
from gaze_object_detector.data.recording import box_problem, MAX_SIDE_PX, Recording
import numpy as np


def add_box_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``--boxes`` file option and its column options to ``parser``."""
    parser.add_argument('--boxes', type=Path, help='box annotations CSV to attach')
    parser.add_argument('--box-frame-col', default='frame',
                        help="column with the scene frame index ('frame', DarkLabel)")
    parser.add_argument('--box-time-col', default=None,
                        help='column with the box time in ns (instead of a frame index)')
    parser.add_argument('--box-cols', nargs=4, default=('x1', 'y1', 'x2', 'y2'),
                        metavar=('X1', 'Y1', 'X2', 'Y2'), help='box coordinate columns')
    parser.add_argument('--box-xywh', action='store_true',
                        help='the four box columns are x, y, width, height')
    parser.add_argument('--box-label-col', default='label', help="label column ('label')")
    parser.add_argument('--box-frame-base', type=FRAME_BASE, default=0,
                        help='index of the first scene frame in the box CSV (0)')


def _frame_index(table: CsvTable, column: str, frame_t: np.ndarray, base: int) -> np.ndarray:
    index = table.times(column)[0] if len(table.rows) else np.zeros(0, np.int64)
    out = index - base
    bad = np.flatnonzero((out < 0) | (out >= len(frame_t)))
    if bad.size:
        line = table.rows[int(bad[0])][0]
        raise RecordingError(f'{table.path}:{line}: frame {index[bad[0]]} is out of range (the '
                             f'recording has {len(frame_t)} frames, first is {base})')
    return out


def _nearest_frame(times: np.ndarray, frame_t: np.ndarray) -> np.ndarray:
    """Index of the nearest scene frame within half a frame period, or -1."""
    if not len(frame_t):
        return np.full(len(times), -1, np.int64)
    right = np.clip(np.searchsorted(frame_t, times), 0, len(frame_t) - 1)
    left = np.clip(right - 1, 0, len(frame_t) - 1)
    near = np.where(np.abs(frame_t[left] - times) <= np.abs(frame_t[right] - times), left, right)
    half = np.median(np.diff(frame_t)) / 2 if len(frame_t) > 1 else 0.0
    return np.where(np.abs(frame_t[near] - times) <= half, near, -1)


def read_box_annotations(path: Path | str, frame_t: np.ndarray, frame_col: str | None = 'frame',
                         time_col: str | None = None,
                         coords: Sequence[str] = ('x1', 'y1', 'x2', 'y2'),
                         label_col: str | None = 'label', frame_base: int = 0,
                         xywh: bool = False, size: tuple[int, int] | None = None,
                         dropped: list[str] | None = None
                         ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Read boxes from a CSV with configurable columns (see the module's rules).

    Either ``frame_col`` (index into ``frame_t``, counted from ``frame_base``) or
    ``time_col`` (ns) locates each box. With ``xywh`` the four ``coords`` columns are x, y,
    width, height. ``size`` (width, height) checks the coordinates (default: only order and
    finiteness); what is dropped is appended to ``dropped``. Returns ``(box_t, boxes (m, 4),
    labels)`` sorted by time.

    Raises:
        RecordingError: missing column, non-numeric value, frame out of range, bad box.
    """
    path = Path(path)
    locator = time_col or frame_col
    if locator is None:
        raise RecordingError(f'{path}: give a frame column or a time column')
    table = CsvTable(path, [locator, *coords] + ([label_col] if label_col else []))
    frame_t = np.asarray(frame_t, np.int64)
    if time_col:
        index = _nearest_frame(table.times(time_col)[0], frame_t)
    else:
        index = _frame_index(table, locator, frame_t, frame_base)
    a, b, c, d = (table.floats(col) for col in coords)
    boxes = np.column_stack([a, b, a + c, b + d] if xywh else [a, b, c, d]).reshape(-1, 4)
    problem = box_problem(boxes, *(size or (MAX_SIDE_PX, MAX_SIDE_PX)))
    if problem is not None:
        raise RecordingError(f'{path}:{table.rows[problem[0]][0]}: {problem[1]}')
    labels = ([text for _, text in table.column(label_col)] if label_col
              else [''] * len(index))
    far = int(np.count_nonzero(index < 0))
    keep = np.flatnonzero(index >= 0)
    _, first = np.unique(index[keep], return_index=True)   # the first box of each frame
    chosen = keep[first]
    notes = [(far, f'box row(s) in {path} more than half a frame period from any scene '
                   'frame: dropped'),
             (len(keep) - len(chosen), f'further box row(s) on an already boxed frame in '
                                       f'{path}: dropped (one looked-at object per frame)')]
    if dropped is not None:
        dropped += [f'{n} {text}' for n, text in notes if n]
    return (frame_t[index[chosen]], boxes[chosen], tuple(labels[i] for i in chosen))


def with_boxes(recording: Recording, box_t: np.ndarray, boxes: np.ndarray,
               labels: Sequence[str]) -> Recording:
    """Return a copy of ``recording`` with the given box annotations."""
    return dataclasses.replace(recording, box_t=box_t, boxes=boxes, box_labels=tuple(labels))


def attach_boxes(recording: Recording, options: dict[str, Any],
                 dropped: list[str]) -> Recording:
    """Attach the box file of ``options['boxes']`` (if given) per the ``--box-*`` options."""
    if not options.get('boxes'):
        return recording
    time_col = options.get('box_time_col')
    box_t, boxes, labels = read_box_annotations(
        options['boxes'], recording.frame_t,
        frame_col=None if time_col else options.get('box_frame_col', 'frame'),
        time_col=time_col, coords=options.get('box_cols', ('x1', 'y1', 'x2', 'y2')),
        label_col=options.get('box_label_col', 'label'),
        frame_base=FRAME_BASE.check(options.get('box_frame_base', 0), '--box-frame-base'),
        xywh=bool(options.get('box_xywh')),
        size=(recording.width, recording.height), dropped=dropped)
    return with_boxes(recording, box_t, boxes, labels)
