"""Pupil Cloud Face Mapper enrichment plus the timeseries export: "a face looked at".

Inputs (column names from Pupil Labs' Face Mapper documentation):

``SOURCE/face_positions.csv`` (``face_detections.csv`` is accepted too)
    ``section id``, ``recording id``, ``timestamp [ns]`` (a scene frame's, within 1 ms),
    ``p1 x [px]``,
    ``p1 y [px]``, ``p2 x [px]``, ``p2 y [px]`` (the face's bounding box corners), landmarks
    (not used). Several faces in one frame are several rows with the same timestamp.
``SOURCE/gaze_on_face.csv``
    ``section id``, ``recording id``, ``timestamp [ns]``, ``gaze on face``.
``--timeseries DIR``
    The timeseries export of the same recordings (pixel gaze, scene frame times).

A frame is looked at when most of its counted ``gaze_on_face.csv`` samples are on a face.
The face looked at is the face box of that frame holding the most of those on-face samples
(their pixel positions from the timeseries, box grown by ``--margin`` px); ties go to the
smaller face. See ``docs/importers.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import PIXELS, SIDE_PX
from gaze_object_detector.data.importers import framing
from gaze_object_detector.data.importers.base import ImportResult
import numpy as np

FORMAT = 'pupil-cloud-face-mapper'
SUMMARY = 'Pupil Cloud Face Mapper enrichment (face boxes, gaze on face) with the timeseries'

ON_COLUMN = 'gaze on face'
BOX_COLUMNS = ('p1 x [px]', 'p1 y [px]', 'p2 x [px]', 'p2 y [px]')
FACE_FILES = ('face_positions.csv', 'face_detections.csv')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the Face Mapper options (SOURCE is the enrichment folder)."""
    parser.add_argument('--timeseries', required=True, type=Path, metavar='DIR',
                        help='Pupil Cloud timeseries export of the same recording(s)')
    parser.add_argument('--label', default='face',
                        help='object label of the face boxes (default: face)')
    parser.add_argument('--margin', type=PIXELS, default=0.0, metavar='PX',
                        help='grow face boxes by PX when choosing the face looked at '
                             '(default 0; the stored box is not grown)')
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene camera resolution (default: from info.json)')


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import a Face Mapper enrichment folder with its timeseries export.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    margin = float(PIXELS.check(options.get('margin') or 0.0, '--margin'))
    source = Path(source)
    timeseries = framing.enrichment_timeseries(source, options, FORMAT, 'Face Mapper')
    drops = framing.DropCounter()
    gaze = framing.read_table(source / 'gaze_on_face.csv', ['recording id', 'timestamp [ns]',
                                                            ON_COLUMN])
    sections = framing.enrichment_sections(gaze, ON_COLUMN, timeseries, drops)
    faces = read_faces(source)
    label = str(options.get('label') or 'face')
    recordings = []
    for section in sections:
        box_t, boxes = _section_boxes(section, faces, margin, drops)
        recordings.append(framing.boxed(section.recording, box_t, boxes, [label] * len(box_t),
                                        source=FORMAT, enrichment_path=str(source)))
    return ImportResult(recordings, drops.lines())


def read_faces(source: Path) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
    """Read the face boxes from ``face_positions.csv``: ``(frame times (k,), boxes)``.

    Raises:
        RecordingError: no face file, bad values, a box with a missing corner.
    """
    path = next((source / name for name in FACE_FILES if (source / name).is_file()),
                source / FACE_FILES[0])
    table = framing.read_table(path, ['timestamp [ns]', *BOX_COLUMNS])
    times: list[int] = []
    boxes: list[tuple[float, float, float, float]] = []
    for row in table.rows:
        times.append(table.time(row, 'timestamp [ns]'))
        x1, y1, x2, y2 = (table.number(row, c) for c in BOX_COLUMNS)
        if not all(np.isfinite([x1, y1, x2, y2])):
            raise RecordingError(f'{path}:{row.line}: face box has an empty corner '
                                 f'({[x1, y1, x2, y2]})')
        boxes.append(framing.corners_box((x1, x2), (y1, y2)))
    return np.asarray(times, dtype=np.int64), boxes


def _section_boxes(section: framing.Section,
                   faces: tuple[np.ndarray, list[tuple[float, float, float, float]]],
                   margin: float,
                   drops: framing.DropCounter) -> tuple[list[int], list[tuple[float, ...]]]:
    rec = section.recording
    index = framing.frame_of_samples(section.sample_t, rec.frame_t)
    pos = np.clip(np.searchsorted(rec.gaze_t, section.sample_t), 0, max(len(rec.gaze_t) - 1, 0))
    xy = rec.gaze_xyz[pos, :2] if len(rec.gaze_t) else np.zeros((len(pos), 2))
    exact = rec.gaze_t[pos] == section.sample_t if len(rec.gaze_t) else np.zeros(len(pos), bool)
    xy = np.where(exact[:, None], xy, np.nan)
    by_frame: dict[int, list[tuple[float, float, float, float]]] = {}
    for frame, face in zip(framing.nearest_frames(faces[0], rec.frame_t).tolist(), faces[1]):
        if frame >= 0:
            by_frame.setdefault(frame, []).append(face)
    box_t: list[int] = []
    boxes: list[tuple[float, ...]] = []
    for i in np.flatnonzero(section.looked_at):
        t = int(rec.frame_t[i])
        candidates = by_frame.get(int(i), [])
        if not candidates:
            drops.add('looked-at frames without a face box in face_positions.csv: no box')
            continue
        lo, hi = np.searchsorted(index, [i, i + 1])   # samples are sorted by time
        mine = lo + np.flatnonzero(section.on[lo:hi] & section.counted[lo:hi])
        best = choose_box(xy[mine], candidates, margin)
        if best is None:
            drops.add('looked-at frames whose on-face gaze lies in none of the face boxes '
                      '(or has no pixel position in the timeseries): no box')
            continue
        box = framing.clip_box(candidates[best], rec.width, rec.height)
        if box is None:
            drops.add('looked-at frames whose face box lies outside the image: no box')
            continue
        box_t.append(t)
        boxes.append(box)
    return box_t, boxes


def choose_box(points: np.ndarray, candidates: list[tuple[float, float, float, float]],
               margin: float) -> int | None:
    """Return the box (grown by ``margin``) holding the most points; ties: the smaller box.

    None when no box holds any point (NaN points are in no box).
    """
    best: int | None = None
    best_key = (0, 0.0)
    for j, (x1, y1, x2, y2) in enumerate(candidates):
        inside = ((points[:, 0] >= x1 - margin) & (points[:, 0] <= x2 + margin)
                  & (points[:, 1] >= y1 - margin) & (points[:, 1] <= y2 + margin))
        hits = int(np.count_nonzero(inside))
        key = (hits, -framing.area((x1, y1, x2, y2)))
        if hits > 0 and (best is None or key > best_key):
            best, best_key = j, key
    return best
