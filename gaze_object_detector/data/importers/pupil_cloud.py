"""Importer of Pupil Cloud exports of Pupil Invisible and Neon recordings (``pupil-cloud``).

Reads ``gaze.csv`` (``timestamp [ns]``, ``gaze x [px]``, ``gaze y [px]``, optional ``worn``:
samples with ``worn`` 0 become invalid and are counted), ``world_timestamps.csv`` (scene
frames) and ``info.json`` (recording id, wearer; Invisible or Neon resolution). These
trackers give no depth: ``z`` is NaN, so only 2D features can be computed.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import re
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import SIDE_PX
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.importers.box_csv import add_box_arguments, attach_boxes
from gaze_object_detector.data.readers import (check_order, CsvTable, present, read_json_object,
                                               scene_frame_times)
from gaze_object_detector.data.recording import (PUPIL_INVISIBLE_RESOLUTION, PUPIL_NEON_RESOLUTION,
                                                 Recording)
import numpy as np

FORMAT = 'pupil-cloud'
SUMMARY = 'Pupil Cloud export folder of a Pupil Invisible or Neon recording'
TIME = 'timestamp [ns]'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of this format (recording naming, resolution, external boxes)."""
    add_naming_arguments(parser)
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene resolution (default: Invisible 1088x1080, or Neon '
                             '1600x1200 when info.json says Neon)')
    add_box_arguments(parser)


def add_naming_arguments(parser: argparse.ArgumentParser) -> None:
    """``--id`` and ``--subject`` (shared with :mod:`.pupil_core`)."""
    parser.add_argument('--id', dest='recording_id', help='recording id (default: from source)')
    parser.add_argument('--subject', help='subject name (default: from source)')


def safe_id(text: str) -> str:
    """Return a recording id made of ``text`` (other characters become ``_``)."""
    cleaned = re.sub(r'[^A-Za-z0-9_.\-]+', '_', text).strip('._-')
    return cleaned or 'recording'


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import the export folder ``source`` (options: recording_id, subject, resolution, box-*)."""
    resolution = options.get('resolution')
    result = read_pupil_cloud(source, recording_id=options.get('recording_id'),
                              resolution=tuple(resolution) if resolution else None,
                              subject=options.get('subject'))
    result.recordings[0] = attach_boxes(result.recordings[0], options, result.dropped)
    return result


def import_pupil_cloud(export_dir: Path | str, recording_id: str | None = None,
                       resolution: tuple[int, int] | None = None,
                       subject: str | None = None) -> Recording:
    """Import a Pupil Cloud export folder as one Recording (see :func:`read_pupil_cloud`)."""
    return read_pupil_cloud(export_dir, recording_id, resolution, subject).recordings[0]


def read_pupil_cloud(export_dir: Path | str, recording_id: str | None = None,
                     resolution: tuple[int, int] | None = None,
                     subject: str | None = None) -> ImportResult:
    """Import a Pupil Cloud export of a Pupil Invisible or Neon recording.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    export_dir = Path(export_dir)
    if not export_dir.is_dir():
        raise RecordingError(f'{export_dir}: export folder not found')
    info_path = export_dir / 'info.json'
    info = read_json_object(info_path) if present(info_path) else {}
    gaze = CsvTable(export_dir / 'gaze.csv', [TIME, 'gaze x [px]', 'gaze y [px]'])
    t, lines = gaze.times(TIME)
    check_order(t, lines, gaze.path, TIME)
    xyz = np.column_stack([gaze.floats('gaze x [px]'), gaze.floats('gaze y [px]'),
                           np.full(len(t), np.nan)]).reshape(-1, 3)
    xyz[~np.isfinite(xyz)] = np.nan
    dropped = []
    if gaze.has('worn'):
        worn = gaze.floats('worn')
        off = (worn == 0) & np.isfinite(xyz[:, 0])
        xyz[worn == 0, :2] = np.nan
        if off.any():
            dropped.append(f'{int(off.sum())} gaze sample(s) with worn = 0: kept as invalid '
                           'samples')
    frames = scene_frame_times(export_dir / 'world_timestamps.csv', seconds=False)
    if resolution is None:
        is_neon = 'module_serial_number' in info or 'Neon' in str(info.get('frame_name', ''))
        resolution = PUPIL_NEON_RESOLUTION if is_neon else PUPIL_INVISIBLE_RESOLUTION
    rid = recording_id or safe_id(str(info.get('recording_id', export_dir.name)))
    meta = {'source': 'pupil_cloud', 'source_path': str(export_dir)}
    if 'start_time' in info:
        meta['start_time_ns'] = info['start_time']
    recording = Recording(
        recording_id=rid, width=resolution[0], height=resolution[1],
        subject=subject or str(info.get('wearer_name') or info.get('wearer_id') or rid),
        gaze_t=t, gaze_xyz=xyz, frame_t=frames, box_t=np.zeros(0, np.int64),
        boxes=np.zeros((0, 4)), box_labels=(), meta=meta)
    return ImportResult([recording], dropped)
