"""Pupil Player surface tracker export (Pupil Core): each tracked surface as an object.

Inputs under ``EXPORT_DIR`` (an ``exports/NNN`` folder of a Pupil Core recording):

``gaze_positions.csv``, ``world_timestamps.csv``
    Gaze and scene frames, read by
    :func:`~gaze_object_detector.data.recording.import_pupil_core` (``norm_pos`` origin
    bottom-left becomes pixels origin top-left, confidence below ``--min-confidence`` makes a
    sample invalid, ``gaze_point_3d_z`` mm becomes depth in m, seconds become ns).
``surfaces/surf_positions_<NAME>.csv``
    One row per frame where the surface was detected: ``world_index, world_timestamp,
    img_to_surf_trans, surf_to_img_trans, num_detected_markers, dist_img_to_surf_trans,
    surf_to_dist_img_trans``; each ``*_trans`` a 3x3 matrix as numpy prints it.
``surfaces/gaze_positions_on_surface_<NAME>.csv``
    One row per gaze sample and frame: ``world_timestamp, world_index, gaze_timestamp,
    x_norm, y_norm, x_scaled, y_scaled, on_surf, confidence``.

Assumptions, from Pupil's surface tracker source (``surface.py``: ``locate``,
``map_from_surf``): ``surf_to_dist_img_trans`` maps normalised surface coordinates (the unit
square, ``(0, 0)`` its bottom-left corner) to pixels of the distorted scene image, origin
top-left, y down, after the homogeneous divide. The box of a frame is the bounding box of
the unit square's four mapped corners, clipped to the image; it does not depend on which
corner is which. Gaze ``norm_pos`` is in the same distorted image. Frames are matched by
``world_timestamp`` (``world_index`` counts from the recording's first frame, not the
export's). See ``docs/importers.md`` for the looked-at rule and the tie rule.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import re
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import SIDE_PX, UNIT
from gaze_object_detector.data.importers import framing
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.importers.pupil_core import import_pupil_core
import numpy as np

FORMAT = 'pupil-player-surface'
SUMMARY = 'Pupil Player surface tracker export (exports/NNN with surfaces/)'

POSITION_COLUMNS = ('world_timestamp', 'surf_to_dist_img_trans')
GAZE_COLUMNS = ('world_timestamp', 'on_surf', 'confidence')
UNIT_SQUARE = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
_NUMBER = re.compile(r'[-+]?(?:nan|inf|(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)', re.IGNORECASE)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the surface tracker options (SOURCE is the ``exports/NNN`` folder)."""
    parser.add_argument('--surface', action='append', required=True, metavar='NAME',
                        help='surface name (the <NAME> of surf_positions_<NAME>.csv); '
                             'repeat for several surfaces')
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help='scene camera resolution, needed when world.intrinsics of the '
                             'recording cannot be read')
    parser.add_argument('--min-confidence', type=UNIT, default=0.6,
                        help='gaze below this confidence is invalid and not counted in the '
                             'looked-at vote (default 0.6)')
    parser.add_argument('--id', dest='recording_id',
                        help='recording id (default: the recording folder name)')
    parser.add_argument('--subject', help='default: the recording id')


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import a Pupil Player export folder with one or more tracked surfaces.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    export_dir = Path(source)
    if not export_dir.is_dir():
        raise RecordingError(f'{export_dir}: export folder not found')
    names = list(options.get('surface') or [])
    if not names:
        raise RecordingError(f'{FORMAT} needs at least one --surface NAME')
    drops = framing.DropCounter()
    notes: list[str] = []
    resolution = recording_resolution(export_dir, options, notes)
    min_conf = float(options.get('min_confidence', 0.6))
    rid = options.get('recording_id') or _default_id(export_dir)
    rec = import_pupil_core(export_dir / 'gaze_positions.csv', resolution, recording_id=rid,
                            subject=options.get('subject'), min_confidence=min_conf,
                            world_timestamps=export_dir / 'world_timestamps.csv')
    candidates: dict[int, list[tuple[float, float, tuple[float, ...], str]]] = {}
    for order, name in enumerate(names):
        boxes = surface_boxes(export_dir, name, rec.frame_t, rec.width, rec.height, drops)
        looked = surface_votes(export_dir, name, rec.frame_t, min_conf, drops)
        for frame, share in looked.items():
            if frame not in boxes:
                drops.add(f'looked-at frames of surface {name!r} without a usable surface '
                          'position: no box')
                continue
            candidates.setdefault(frame, []).append(
                (share, -framing.area(boxes[frame]), boxes[frame], name))
    box_t, chosen, labels = [], [], []
    for frame in sorted(candidates):
        options_here = candidates[frame]
        if len(options_here) > 1:
            drops.add('frames looked at on several surfaces: kept the surface with the '
                      'highest on-surface share (ties: the smaller box, then --surface order)')
        best = max(options_here, key=lambda c: (c[0], c[1], -names.index(c[3])))
        box_t.append(int(rec.frame_t[frame]))
        chosen.append(best[2])
        labels.append(best[3])
    rec = framing.boxed(rec, box_t, chosen, labels, source=FORMAT,
                        source_path=str(export_dir), surfaces=names)
    return ImportResult([rec], notes + drops.lines())


def _default_id(export_dir: Path) -> str:
    folder = export_dir.parent.parent if export_dir.parent.name == 'exports' else export_dir
    cleaned = re.sub(r'[^A-Za-z0-9_.\-]+', '_', folder.resolve().name).strip('._-')
    return cleaned or 'recording'


def recording_resolution(export_dir: Path, options: dict[str, Any],
                         notes: list[str]) -> tuple[int, int]:
    """Return the scene resolution: ``world.intrinsics`` two levels up, else ``--resolution``.

    ``world.intrinsics`` is a msgpack file; it is read only when the ``msgpack`` package is
    installed (a line in ``notes`` says when it was not). When both are there and disagree,
    that is an error.

    Raises:
        RecordingError: neither is available, or they disagree.
    """
    given = framing.resolution_option(options)
    path = export_dir.parent.parent / 'world.intrinsics'
    found: list[tuple[int, int]] = []
    if path.is_file():
        try:
            import msgpack  # optional: Pupil's own format
        except ImportError:
            notes.append(f'{path} not read: the msgpack package is not installed; '
                         '--resolution is used')
        else:
            found = _intrinsics_resolutions(path, msgpack)
    if given is not None:
        if found and given not in found:
            raise RecordingError(f'--resolution {given[0]} {given[1]} disagrees with {path} '
                                 f'(camera resolution(s) {found})')
        return given
    if len(found) == 1:
        return found[0]
    if found:
        raise RecordingError(f'{path} holds several resolutions {found}; choose one with '
                             '--resolution W H')
    raise RecordingError(f'{export_dir}: the scene resolution is unknown (no readable '
                         f'{path}); give --resolution W H')


def _intrinsics_resolutions(path: Path, msgpack: Any) -> list[tuple[int, int]]:
    try:
        data = msgpack.unpackb(path.read_bytes(), raw=False, strict_map_key=False)
    except (OSError, ValueError, TypeError) as err:
        raise RecordingError(f'{path}: not a readable intrinsics file: {err}') from err
    found = []
    for value in (data.values() if isinstance(data, dict) else []):
        size = value.get('resolution') if isinstance(value, dict) else None
        if isinstance(size, (list, tuple)) and len(size) == 2:
            found.append((SIDE_PX.check(size[0], f'{path}: resolution'),
                          SIDE_PX.check(size[1], f'{path}: resolution')))
    return found


def parse_matrix(text: str, where: str) -> np.ndarray:
    """Parse a 3x3 matrix from bracketed text as numpy prints it (commas allowed).

    Raises:
        RecordingError: not nine numbers in brackets (``where`` names file, line, column).
    """
    body = text.strip()
    numbers = _NUMBER.findall(body)
    rest = _NUMBER.sub(' ', body)
    if not body.startswith('[') or re.sub(r'[\s,\[\]]', '', rest) or len(numbers) != 9:
        raise RecordingError(f'{where}: expected a 3x3 matrix as bracketed text (9 numbers), '
                             f'got {body[:80]!r}')
    matrix = np.array([float(v) for v in numbers], dtype=np.float64).reshape(3, 3)
    if not np.isfinite(matrix).all():
        raise RecordingError(f'{where}: matrix has a non-finite entry: {body[:80]!r}')
    return matrix


def surface_box(matrix: np.ndarray) -> tuple[float, float, float, float] | None:
    """Return the pixel bounding box of the unit square mapped by ``matrix`` (None: degenerate).

    Degenerate: a corner maps to or behind the camera plane (homogeneous w <= 0).
    """
    mapped = UNIT_SQUARE @ matrix.T
    w = mapped[:, 2]
    if not np.all(w > 1e-12):
        return None
    xy = mapped[:, :2] / w[:, None]
    return framing.corners_box(xy[:, 0].tolist(), xy[:, 1].tolist())


def match_frames(times_s: np.ndarray, frame_t: np.ndarray) -> np.ndarray:
    """Return the scene frame index of each time in seconds (-1: none within 1 ms)."""
    return framing.nearest_frames(np.round(times_s * 1e9).astype(np.int64), frame_t)


def surface_boxes(export_dir: Path, name: str, frame_t: np.ndarray, width: int, height: int,
                  drops: framing.DropCounter) -> dict[int, tuple[float, float, float, float]]:
    """Return the clipped surface box per scene frame index where it was detected."""
    path = export_dir / 'surfaces' / f'surf_positions_{name}.csv'
    table = framing.read_table(path, POSITION_COLUMNS)
    times = np.array([table.number(r, 'world_timestamp', math.nan) for r in table.rows])
    for row, t in zip(table.rows, times):
        if not math.isfinite(t):
            raise RecordingError(f'{path}:{row.line}: world_timestamp is missing')
    frames = match_frames(times, frame_t)
    boxes: dict[int, tuple[float, float, float, float]] = {}
    for row, frame in zip(table.rows, frames.tolist()):
        matrix = parse_matrix(table.text(row, 'surf_to_dist_img_trans'),
                              f'{path}:{row.line}: column surf_to_dist_img_trans')
        if frame < 0:
            drops.add(f'rows of {path.name} at no scene frame of world_timestamps.csv: '
                      'left out')
            continue
        box = surface_box(matrix)
        clipped = framing.clip_box(box, width, height) if box is not None else None
        if clipped is None:
            drops.add(f'rows of {path.name} whose surface is outside the image (or behind '
                      'the camera): no box')
            continue
        boxes[frame] = clipped
    return boxes


def surface_votes(export_dir: Path, name: str, frame_t: np.ndarray, min_confidence: float,
                  drops: framing.DropCounter) -> dict[int, float]:
    """Return the on-surface share per looked-at frame index (majority of confident samples)."""
    path = export_dir / 'surfaces' / f'gaze_positions_on_surface_{name}.csv'
    table = framing.read_table(path, GAZE_COLUMNS)
    times = np.array([table.number(r, 'world_timestamp') for r in table.rows])
    on = np.array([table.boolean(r, 'on_surf') for r in table.rows], dtype=bool)
    conf = np.array([table.number(r, 'confidence') for r in table.rows])
    frames = match_frames(np.nan_to_num(times, nan=-1.0), frame_t)
    confident = conf >= min_confidence
    drops.add(f'rows of {path.name} below confidence {min_confidence}: not counted in the '
              'looked-at vote', int(np.count_nonzero(~confident)))
    drops.add(f'rows of {path.name} at no scene frame of world_timestamps.csv: left out',
              int(np.count_nonzero(frames < 0)))
    keep = confident & (frames >= 0)
    n_on = np.bincount(frames[keep], weights=on[keep].astype(float), minlength=len(frame_t))
    n_all = np.bincount(frames[keep], minlength=len(frame_t))
    return {int(i): float(n_on[i] / n_all[i]) for i in np.flatnonzero(n_all)
            if framing.majority(int(n_on[i]), int(n_all[i]))}
