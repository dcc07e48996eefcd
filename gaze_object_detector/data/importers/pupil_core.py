"""Importer of Pupil Core (Pupil Player) ``gaze_positions.csv`` (``pupil-core``).

``norm_pos_x``/``norm_pos_y`` are normalised with the origin bottom-left and become pixels
with the origin top-left; ``gaze_timestamp`` (seconds) becomes nanoseconds;
``gaze_point_3d_z`` (mm, where present) becomes depth in metres (non-positive depth is
unknown). Samples with ``confidence`` below ``--min-confidence`` are kept as invalid and
counted. Rows repeating the previous row's timestamp (binocular mapping can emit them) are
dropped and counted; rows going backwards are an error. Scene frames come from a
``--world-timestamps`` CSV (``timestamp [ns]`` or ``# timestamps [seconds]``) if given, else
at 30 Hz over the gaze span.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import SIDE_PX, UNIT
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.importers.box_csv import add_box_arguments, attach_boxes
from gaze_object_detector.data.importers.pupil_cloud import add_naming_arguments, safe_id
from gaze_object_detector.data.readers import (check_order, CsvTable, scene_frame_times,
                                               seconds_to_ns)
from gaze_object_detector.data.recording import MAX_SCENE_FRAMES, Recording
import numpy as np

FORMAT = 'pupil-core'
SUMMARY = 'gaze_positions.csv of a Pupil Core recording exported by Pupil Player'
DEFAULT_SCENE_RATE_HZ = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of this format."""
    add_naming_arguments(parser)
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene camera resolution in pixels (required)')
    parser.add_argument('--world-timestamps', type=Path,
                        help='scene frame timestamps CSV (default: 30 Hz over the gaze span)')
    parser.add_argument('--min-confidence', type=UNIT, default=0.6,
                        help='samples below this confidence are invalid (0.6)')
    add_box_arguments(parser)


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import ``source`` (a gaze_positions.csv) with the parsed ``options``."""
    resolution = options.get('resolution')
    if not resolution:
        raise RecordingError(f'{source}: pupil-core needs --resolution W H (the scene camera '
                             'size in pixels)')
    result = read_pupil_core(
        source, tuple(resolution), recording_id=options.get('recording_id'),
        subject=options.get('subject'), min_confidence=float(options.get('min_confidence', 0.6)),
        world_timestamps=options.get('world_timestamps'))
    result.recordings[0] = attach_boxes(result.recordings[0], options, result.dropped)
    return result


def import_pupil_core(gaze_positions: Path | str, resolution: tuple[int, int],
                      recording_id: str | None = None, subject: str | None = None,
                      min_confidence: float = 0.6,
                      world_timestamps: Path | str | None = None,
                      scene_rate_hz: float = DEFAULT_SCENE_RATE_HZ) -> Recording:
    """Import a ``gaze_positions.csv`` as one Recording (see :func:`read_pupil_core`)."""
    return read_pupil_core(gaze_positions, resolution, recording_id, subject, min_confidence,
                           world_timestamps, scene_rate_hz).recordings[0]


def _gaze(path: Path, resolution: tuple[int, int], min_confidence: float,
          dropped: list[str]) -> tuple[np.ndarray, np.ndarray]:
    width, height = resolution
    UNIT.check(min_confidence, '--min-confidence')
    table = CsvTable(path, ['gaze_timestamp', 'norm_pos_x', 'norm_pos_y'])
    t = np.asarray([seconds_to_ns(v, path, line, 'gaze_timestamp') for v, (line, _)
                    in zip(table.floats('gaze_timestamp'), table.rows)], dtype=np.int64)
    lines = [line for line, _ in table.rows]
    check_order(t, lines, path, 'gaze_timestamp', strict=False)
    nx, ny = table.floats('norm_pos_x'), table.floats('norm_pos_y')
    z = (table.floats('gaze_point_3d_z') / 1000.0 if table.has('gaze_point_3d_z')
         else np.full(len(t), np.nan))
    if table.has('confidence'):
        low = table.floats('confidence') < min_confidence
        if low.any():
            dropped.append(f'{int(low.sum())} gaze row(s) below confidence {min_confidence}: '
                           'kept as invalid samples')
        nx, ny = np.where(low, np.nan, nx), np.where(low, np.nan, ny)
    with np.errstate(invalid='ignore', over='ignore'):
        xyz = np.column_stack([nx * width, (1.0 - ny) * height, z]).reshape(-1, 3)
        xyz[~np.isfinite(xyz)] = np.nan
        xyz[xyz[:, 2] <= 0, 2] = np.nan
    keep = np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, bool)
    if not keep.all():
        dropped.append(f'{int((~keep).sum())} gaze row(s) repeating the previous timestamp: '
                       'dropped (the first is kept)')
    return t[keep], xyz[keep]


def _frames(world_timestamps: Path | str | None, t: np.ndarray,
            scene_rate_hz: float) -> np.ndarray:
    if world_timestamps is not None:
        return scene_frame_times(world_timestamps)
    if not len(t):
        return np.zeros(0, np.int64)
    period = 1e9 / scene_rate_hz
    count = int((t[-1] - t[0]) // period) + 1
    if count > MAX_SCENE_FRAMES:
        raise RecordingError(f'gaze spans {count} scene frames at {scene_rate_hz} Hz; at most '
                             f'{MAX_SCENE_FRAMES} are allowed')
    return t[0] + np.round(np.arange(count) * period).astype(np.int64)


def read_pupil_core(gaze_positions: Path | str, resolution: tuple[int, int],
                    recording_id: str | None = None, subject: str | None = None,
                    min_confidence: float = 0.6,
                    world_timestamps: Path | str | None = None,
                    scene_rate_hz: float = DEFAULT_SCENE_RATE_HZ) -> ImportResult:
    """Import Pupil Core (Pupil Player) ``gaze_positions.csv`` (see the module's rules).

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    path = Path(gaze_positions)
    width, height = resolution
    dropped: list[str] = []
    t, xyz = _gaze(path, (width, height), min_confidence, dropped)
    frame_t = _frames(world_timestamps, t, scene_rate_hz)
    rid = recording_id or safe_id(path.parent.name or path.stem)
    recording = Recording(recording_id=rid, width=width, height=height,
                          subject=subject or rid, gaze_t=t, gaze_xyz=xyz, frame_t=frame_t,
                          box_t=np.zeros(0, np.int64), boxes=np.zeros((0, 4)), box_labels=(),
                          meta={'source': 'pupil_core', 'source_path': str(path)})
    return ImportResult([recording], dropped)
