"""Box tracks from any annotation tool (MOT / CVAT-for-video MOT export) on a gaze recording.

``SOURCE`` is a CSV of boxes per scene frame and track:

* MOT style, no header: ``frame, id, bb_left, bb_top, bb_width, bb_height, conf, ...``
  (frame 1-based; rows with ``conf`` 0, MOT's "ignore" flag, are left out);
* or with a header naming ``frame``, ``id`` (or ``track_id``) and either ``x, y, w, h``
  (or ``bb_left, bb_top, bb_width, bb_height``) or ``x1, y1, x2, y2``; an optional
  ``label`` column names the object.

The gaze comes from ``--gaze``: a native recording folder (``recording.json``), a Pupil Cloud
timeseries export (``gaze.csv`` with ``gaze x [px]``), or a Pupil Core export
(``gaze_positions.csv``; needs ``--resolution``). Frame ``k`` of the track file is the
recording's scene frame ``k - --frame-base``.

The looked-at box of a frame (the gaze-in-box rule): take the frame's valid gaze samples
(latest frame at or before each sample); their median point (x and y medians); the boxes of
that frame grown by ``--margin`` px on every side that contain it; of those, the smallest
(by its own, ungrown area); ties: the lower track id. No valid sample or no containing box:
the frame has no box. The stored box is the track's box clipped to the image.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import FRAME_BASE, PIXELS, SIDE_PX
from gaze_object_detector.data.importers import framing
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.importers.pupil_core import import_pupil_core
from gaze_object_detector.data.recording import read_recording, Recording
import numpy as np

FORMAT = 'box-tracks'
SUMMARY = 'MOT / CVAT-style box tracks (frame, id, x, y, w, h) applied to a gaze recording'

XYWH = (('x', 'y', 'w', 'h'), ('bb_left', 'bb_top', 'bb_width', 'bb_height'))
XYXY = ('x1', 'y1', 'x2', 'y2')
MOT_COLUMNS = ('frame', 'id', 'bb_left', 'bb_top', 'bb_width', 'bb_height', 'conf')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the box track options (SOURCE is the track CSV)."""
    parser.add_argument('--gaze', required=True, type=Path, metavar='DIR',
                        help='the gaze recording: native folder, Pupil Cloud export, or '
                             'Pupil Core export folder')
    parser.add_argument('--margin', type=PIXELS, default=10.0, metavar='PX',
                        help='grow boxes by PX when testing the median gaze point '
                             '(default 10)')
    parser.add_argument('--frame-base', type=FRAME_BASE, default=1,
                        help='number of the first scene frame in the track file '
                             '(MOT: 1, the default)')
    parser.add_argument('--label', default='object',
                        help='label prefix when the file has no label column: '
                             '"<label> <id>" (default: object)')
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene resolution (Pupil Core gaze; overrides Pupil Cloud)')
    parser.add_argument('--id', dest='recording_id',
                        help='recording id (default: the id of the gaze recording)')


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import box tracks onto a gaze recording, choosing each frame's looked-at box.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    source = Path(source)
    if options.get('gaze') is None:
        raise RecordingError(f'{FORMAT} needs --gaze DIR (the gaze recording)')
    margin = float(PIXELS.check(options.get('margin', 10.0), '--margin'))
    rec = read_gaze(Path(options['gaze']), options)
    drops = framing.DropCounter()
    tracks = read_tracks(source, str(options.get('label') or 'object'), drops)
    base = FRAME_BASE.check(options.get('frame_base', 1), '--frame-base')
    by_frame: dict[int, list[tuple[int, tuple[float, float, float, float], str]]] = {}
    for frame, track, box, label in tracks:
        index = frame - base
        if not 0 <= index < len(rec.frame_t):
            drops.add(f'track rows at frames outside the {len(rec.frame_t)} scene frames of the '
                      f'recording (numbered from {base}): left out')
            continue
        by_frame.setdefault(index, []).append((track, box, label))
    box_t, boxes, labels = _choose(rec, by_frame, margin, drops)
    if options.get('recording_id'):
        rec = dataclasses.replace(rec, recording_id=str(options['recording_id']))
    rec = framing.boxed(rec, box_t, boxes, labels, source=FORMAT, tracks_path=str(source),
                        margin_px=margin)
    return ImportResult([rec], drops.lines())


def read_gaze(folder: Path, options: dict[str, Any]) -> Recording:
    """Read the gaze recording of ``--gaze``: native, Pupil Cloud or Pupil Core, by its files.

    Raises:
        RecordingError: an unknown folder layout, or Pupil Core without ``--resolution``.
    """
    resolution = framing.resolution_option(options)
    if (folder / 'recording.json').is_file():
        return read_recording(folder)
    if (folder / 'gaze.csv').is_file():
        return import_pupil_cloud(folder, resolution=resolution)
    if (folder / 'gaze_positions.csv').is_file():
        if resolution is None:
            raise RecordingError(f'{folder}: Pupil Core gaze needs --resolution W H')
        world = folder / 'world_timestamps.csv'
        return import_pupil_core(folder / 'gaze_positions.csv', resolution,
                                 world_timestamps=world if world.is_file() else None)
    raise RecordingError(f'{folder}: not a gaze recording (--gaze): expected recording.json '
                         '(native), gaze.csv (Pupil Cloud) or gaze_positions.csv (Pupil Core)')


def read_tracks(path: Path, prefix: str, drops: framing.DropCounter
                ) -> list[tuple[int, int, tuple[float, float, float, float], str]]:
    """Rows of a track file as ``(frame, track id, (x1, y1, x2, y2), label)``.

    A file whose first cell is a number is MOT style without header; otherwise the first
    row names the columns. Every row has as many cells as the first (``CsvTable``'s rule).

    Raises:
        RecordingError: missing file, a row with too few cells, bad numbers, negative size.
    """
    table = framing.read_table(path, [], headerless=_mot_columns)
    return _rows(table, prefix, drops)


def _mot_columns(first: list[str]) -> list[str] | None:
    """MOT column names (then ``col8``, ...) when the first row is data (a number first)."""
    try:
        float(first[0])
    except ValueError:
        return None
    extra = [f'col{k + 1}' for k in range(len(MOT_COLUMNS), len(first))]
    return list(MOT_COLUMNS[:max(len(first), 6)]) + extra   # conf (7th) is optional


def _rows(table: framing.Table, prefix: str, drops: framing.DropCounter
          ) -> list[tuple[int, int, tuple[float, float, float, float], str]]:
    cols = table.columns
    track_col = 'id' if 'id' in cols else 'track_id'
    xywh = next((names for names in XYWH if all(n in cols for n in names)), None)
    has_box = xywh is not None or all(n in cols for n in XYXY)
    if 'frame' not in cols or track_col not in cols or not has_box:
        raise RecordingError(f'{table.path}:1: need columns frame, id (or track_id) and '
                             f'x, y, w, h (or bb_left, bb_top, bb_width, bb_height, or '
                             f'x1, y1, x2, y2); found {cols}')
    out = []
    for row in table.rows:
        for name in ('frame', track_col, *(xywh or XYXY)):
            if table.text(row, name) == '':
                raise RecordingError(f'{table.path}:{row.line}: column {name!r} is empty '
                                     '(MOT rows need frame,id,x,y,w,h)')
        if 'conf' in cols and table.text(row, 'conf') and table.number(row, 'conf') == 0:
            drops.add('track rows with conf 0 (MOT\'s "ignore" flag): left out')
            continue
        a, b, c, d = (table.number(row, n) for n in (xywh or XYXY))
        box = (a, b, a + c, b + d) if xywh else (a, b, c, d)
        if not all(math.isfinite(v) for v in box) or box[2] < box[0] or box[3] < box[1]:
            raise RecordingError(f'{table.path}:{row.line}: bad box {list(box)} (width and '
                                 'height must be >= 0, coordinates finite)')
        track = table.integer(row, track_col)
        label = table.text(row, 'label') or f'{prefix} {track}'
        out.append((table.integer(row, 'frame'), track, box, label))
    return out


def _choose(rec: Recording,
            by_frame: dict[int, list[tuple[int, tuple[float, float, float, float], str]]],
            margin: float, drops: framing.DropCounter
            ) -> tuple[list[int], list[tuple[float, float, float, float]], list[str]]:
    index = framing.frame_of_samples(rec.gaze_t, rec.frame_t)
    valid = rec.valid
    box_t, boxes, labels = [], [], []
    for frame in sorted(by_frame):
        lo, hi = np.searchsorted(index, [frame, frame + 1])   # index is non-decreasing
        mine = lo + np.flatnonzero(valid[lo:hi])
        if not len(mine):
            drops.add('annotated frames without a valid gaze sample: no box')
            continue
        gx, gy = np.median(rec.gaze_xyz[mine, 0]), np.median(rec.gaze_xyz[mine, 1])
        hits = [(framing.area(box), track, box, label) for track, box, label in by_frame[frame]
                if box[0] - margin <= gx <= box[2] + margin
                and box[1] - margin <= gy <= box[3] + margin]
        if not hits:
            continue
        if len(hits) > 1:
            drops.add('frames whose median gaze is in several boxes: kept the smallest (ties: '
                      'the lower track id)')
        _, _, box, label = min(hits, key=lambda h: (h[0], h[1]))
        clipped = framing.clip_box(box, rec.width, rec.height)
        if clipped is None:
            drops.add('looked-at boxes outside the image: no box')
            continue
        box_t.append(int(rec.frame_t[frame]))
        boxes.append(clipped)
        labels.append(label)
    return box_t, boxes, labels
