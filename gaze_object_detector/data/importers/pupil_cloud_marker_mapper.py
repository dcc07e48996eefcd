"""Pupil Cloud Marker Mapper enrichment plus the timeseries export: the surface as the object.

Inputs (column names from Pupil Labs' Marker Mapper documentation):

``SOURCE/gaze.csv`` (the enrichment's)
    ``section id``, ``recording id``, ``timestamp [ns]``, ``gaze detected on surface``
    (and the surface coordinates, not used).
``SOURCE/surface_positions.csv``
    ``section id``, ``timestamp [ns]`` (a scene frame's, matched within 1 ms),
    ``detected markers``,
    ``tl x [px]``, ``tl y [px]``, ``tr x [px]``, ``tr y [px]``, ``br x [px]``, ``br y [px]``,
    ``bl x [px]``, ``bl y [px]``; corners empty when the surface was not localized.
``--timeseries DIR``
    The "Timeseries Data" export of the same recordings (``gaze.csv`` with pixel gaze,
    ``world_timestamps.csv``, ``info.json``): one recording folder or a folder of them.

A scene frame's box is the bounding box of the four corners, clipped to the image; the
frame is looked at when most of its enrichment gaze samples are ``gaze detected on
surface`` (samples the timeseries marks not worn are not counted). Each enrichment section
becomes one recording. See ``docs/importers.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gaze_object_detector.core.ranges import SIDE_PX
from gaze_object_detector.data.importers import framing
from gaze_object_detector.data.importers.base import ImportResult
import numpy as np

FORMAT = 'pupil-cloud-marker-mapper'
SUMMARY = ('Pupil Cloud Marker Mapper enrichment (surface corners, gaze on surface) with '
           'the timeseries export')

ON_COLUMN = 'gaze detected on surface'
CORNERS = ('tl', 'tr', 'br', 'bl')
CORNER_COLUMNS = tuple(f'{c} {axis} [px]' for c in CORNERS for axis in ('x', 'y'))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the Marker Mapper options (SOURCE is the enrichment folder)."""
    parser.add_argument('--timeseries', required=True, type=Path, metavar='DIR',
                        help='Pupil Cloud timeseries export of the same recording(s)')
    parser.add_argument('--label', default='surface',
                        help='object label of the surface boxes (default: surface)')
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene camera resolution (default: from info.json, '
                             'Invisible or Neon)')


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import a Marker Mapper enrichment folder with its timeseries export.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    source = Path(source)
    timeseries = framing.enrichment_timeseries(source, options, FORMAT, 'Marker Mapper')
    drops = framing.DropCounter()
    gaze = framing.read_table(source / 'gaze.csv', ['recording id', 'timestamp [ns]',
                                                    ON_COLUMN])
    sections = framing.enrichment_sections(gaze, ON_COLUMN, timeseries, drops)
    positions = read_surface_positions(source / 'surface_positions.csv', drops)
    label = str(options.get('label') or 'surface')
    recordings = []
    used = np.zeros(len(positions[0]), dtype=bool)
    for section in sections:
        rec = section.recording
        at = framing.nearest_frames(positions[0], rec.frame_t)
        used |= at >= 0
        row_of = {int(frame): k for k, frame in enumerate(at.tolist()) if frame >= 0}
        box_t, boxes = [], []
        for i in np.flatnonzero(section.looked_at).tolist():
            if i not in row_of:
                drops.add('looked-at frames without a surface position (not localized): no '
                          'box')
                continue
            box = framing.clip_box(positions[1][row_of[i]], rec.width, rec.height)
            if box is None:
                drops.add('looked-at frames whose surface lies outside the image: no box')
                continue
            box_t.append(int(rec.frame_t[i]))
            boxes.append(box)
        recordings.append(framing.boxed(rec, box_t, boxes, [label] * len(box_t),
                                        source=FORMAT, enrichment_path=str(source)))
    drops.add('surface positions at no scene frame of an imported section: left out',
              int(np.count_nonzero(~used)))
    return ImportResult(recordings, drops.lines())


def read_surface_positions(path: Path,
                           drops: framing.DropCounter) -> tuple[np.ndarray, np.ndarray]:
    """Read ``surface_positions.csv``: ``(frame times (k,) sorted, corner boxes (k, 4))``.

    Rows with an empty corner (surface not localized) are counted in ``drops`` and left out.
    """
    table = framing.read_table(path, ['timestamp [ns]', *CORNER_COLUMNS])
    times: list[int] = []
    boxes: list[tuple[float, float, float, float]] = []
    for row in table.rows:
        t = table.time(row, 'timestamp [ns]')
        values = [table.number(row, c) for c in CORNER_COLUMNS]
        if not all(np.isfinite(values)):
            drops.add('surface position rows with empty corners (not localized): no box')
            continue
        times.append(t)
        boxes.append(framing.corners_box(values[0::2], values[1::2]))
    order = np.argsort(np.asarray(times, np.int64), kind='stable')
    return (np.asarray(times, np.int64)[order],
            np.array(boxes, np.float64).reshape(-1, 4)[order])
