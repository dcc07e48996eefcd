"""Shared parts of the annotation importers: CSV tables, gaze-to-frame mapping, votes, boxes.

Used by :mod:`.pupil_player_surface`, :mod:`.pupil_cloud_marker_mapper`,
:mod:`.pupil_cloud_face_mapper` and :mod:`.box_tracks`. Not an importer itself (it is not in
the format table). Pure Python and NumPy.

Rules shared by those importers (``docs/importers.md`` states them for users):

* A gaze sample belongs to the scene frame shown when it was taken: the latest frame whose
  timestamp is at or before the sample's (:func:`frame_of_samples`). Samples before the
  first frame belong to no frame.
* A frame is "looked at" when strictly more than half of its counted samples say so
  (:func:`majority`); a frame without counted samples is not looked at.
* Boxes are clipped to the image ``[0, width] x [0, height]``; a box with no area left
  after clipping is dropped (:func:`clip_box`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import dataclasses
import math
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import SIDE_PX
from gaze_object_detector.data.importers.pupil_cloud import import_pupil_cloud
from gaze_object_detector.data.readers import (CsvTable, MAX_TIME_NS, parse_float, parse_time,
                                               present, read_json_object)
from gaze_object_detector.data.recording import Recording
import numpy as np

_TRUE = frozenset({'true', '1', '1.0', 'yes'})
_FALSE = frozenset({'false', '0', '0.0', 'no'})


@dataclasses.dataclass
class Row:
    """One CSV record: its first line number in the file and its cells by column name."""

    line: int
    cells: dict[str, str]


@dataclasses.dataclass
class Table:
    """A CSV file read whole by :class:`~..readers.CsvTable`: path, column names and rows.

    Cells are read by one rule each: :meth:`number` (finite; empty is missing),
    :meth:`integer` (whole, ``|n| < 2**62``), :meth:`time` (ns timestamps as
    :func:`~..readers.parse_time`), :meth:`boolean` and :meth:`text`.
    """

    path: Path
    columns: list[str]
    rows: list[Row]

    def number(self, row: Row, column: str, missing: float = math.nan) -> float:
        """Return the cell as a finite float; an empty cell is ``missing``."""
        text = self.text(row, column)
        if text == '':
            return missing
        value = parse_float(text, self.path, row.line, column)
        if not math.isfinite(value):
            raise RecordingError(f'{self.path}:{row.line}: column {column!r}: {text[:40]!r} is '
                                 'not a finite number')
        return value

    def integer(self, row: Row, column: str) -> int:
        """Return the cell as a whole number (``12`` or ``12.0``) of magnitude below 2**62."""
        text = self.text(row, column)
        try:
            value = int(text)
        except ValueError:
            number = self.number(row, column)
            if not math.isfinite(number) or number != int(number):
                raise RecordingError(f'{self.path}:{row.line}: column {column!r}: {text!r} is '
                                     'not an integer') from None
            value = int(number)
        if not -MAX_TIME_NS < value < MAX_TIME_NS:
            raise RecordingError(f'{self.path}:{row.line}: column {column!r}: {text[:40]} is '
                                 'outside (-2**62, 2**62)')
        return value

    def time(self, row: Row, column: str) -> int:
        """Return the cell as an integer timestamp in ns (in ``[0, 2**62)``)."""
        return parse_time(self.text(row, column), self.path, row.line, column)

    def boolean(self, row: Row, column: str) -> bool:
        """Return the cell as a boolean: ``True``/``False`` (any case), ``1``/``0``."""
        text = self.text(row, column).lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise RecordingError(f'{self.path}:{row.line}: column {column!r}: {text[:40]!r} is not '
                             'a boolean (allowed: True, False, 1, 0)')

    def text(self, row: Row, column: str) -> str:
        """Return the cell stripped of white space ('' when the column is absent)."""
        return (row.cells.get(column) or '').strip()


def read_table(path: Path, required: Sequence[str],
               headerless: Callable[[list[str]], Sequence[str] | None] | None = None) -> Table:
    """Read a CSV file with :class:`~..readers.CsvTable` and its rules.

    Every name in ``required`` must be a column; ``headerless`` as for ``CsvTable``.

    Raises:
        RecordingError: naming the file and line of the first problem.
    """
    table = CsvTable(path, required, headerless)
    rows = [Row(line, dict(zip(table.fields, cells))) for line, cells in table.rows]
    return Table(table.path, table.fields, rows)


def frame_of_samples(sample_t: np.ndarray, frame_t: np.ndarray) -> np.ndarray:
    """Return the index of the scene frame of each sample, -1 before the first frame.

    A sample belongs to the latest frame whose timestamp is at or before it.
    """
    index = np.searchsorted(frame_t, sample_t, side='right') - 1
    return index.astype(np.int64)


#: A timestamp of an annotation row and a scene frame's are the same frame within this.
FRAME_TOLERANCE_NS = 1_000_000


def nearest_frames(t_ns: np.ndarray, frame_t: np.ndarray,
                   tolerance_ns: int = FRAME_TOLERANCE_NS) -> np.ndarray:
    """Return the nearest scene frame's index per time (-1: none within ``tolerance_ns``)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    if len(frame_t) == 0:
        return np.full(len(t_ns), -1, dtype=np.int64)
    right = np.clip(np.searchsorted(frame_t, t_ns), 0, len(frame_t) - 1)
    left = np.clip(right - 1, 0, len(frame_t) - 1)
    nearest = np.where(np.abs(frame_t[left] - t_ns) <= np.abs(frame_t[right] - t_ns),
                       left, right)
    return np.where(np.abs(frame_t[nearest] - t_ns) <= tolerance_ns, nearest, -1)


def majority(on: int, counted: int) -> bool:
    """Decide: strictly more than half of the counted samples are on the object."""
    return counted > 0 and 2 * on > counted


def clip_box(box: Sequence[float], width: int,
             height: int) -> tuple[float, float, float, float] | None:
    """Clip the box to the image; None when nothing (no area) is left."""
    x1, y1, x2, y2 = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        return None
    x1, x2 = min(max(x1, 0.0), width), min(max(x2, 0.0), width)
    y1, y2 = min(max(y1, 0.0), height), min(max(y2, 0.0), height)
    if x2 <= x1 or y2 <= y1:
        return None
    return x1, y1, x2, y2


def corners_box(xs: Sequence[float], ys: Sequence[float]) -> tuple[float, float, float, float]:
    """Return the axis-aligned bounding box of corner points."""
    return float(min(xs)), float(min(ys)), float(max(xs)), float(max(ys))


def area(box: Sequence[float]) -> float:
    """Return the area of an x1, y1, x2, y2 box."""
    return max(float(box[2]) - float(box[0]), 0.0) * max(float(box[3]) - float(box[1]), 0.0)


def resolution_option(options: dict[str, Any]) -> tuple[int, int] | None:
    """Return ``options['resolution']`` as ``(width, height)``, None when not given.

    Raises:
        GazeDetectorError: not two integers in ``ranges.SIDE_PX``'s range.
    """
    value = options.get('resolution')
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or len(value) != 2:
        raise RecordingError(f'--resolution: expected W H (two integers), got {value!r}')
    width, height = (int(SIDE_PX.check(v, '--resolution')) for v in value)
    return width, height


class DropCounter:
    """Counts of dropped inputs by reason, rendered as ``ImportResult.dropped`` lines."""

    def __init__(self) -> None:
        """Start with no drops."""
        self._counts: dict[str, int] = {}

    def add(self, reason: str, count: int = 1) -> None:
        """Count ``count`` inputs dropped for ``reason`` (a phrase after the count)."""
        if count > 0:
            self._counts[reason] = self._counts.get(reason, 0) + int(count)

    def count(self, reason: str) -> int:
        """Return how many were dropped for ``reason`` so far."""
        return self._counts.get(reason, 0)

    def lines(self) -> list[str]:
        """One ``'<count> <reason>'`` line per reason, in first-seen order."""
        return [f'{n} {reason}' for reason, n in self._counts.items()]


def group_by(keys: Sequence[Any]) -> Iterator[tuple[Any, list[int]]]:
    """Yield ``(key, positions)`` for each distinct key, in first-seen order."""
    groups: dict[Any, list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    yield from groups.items()


def vote_frames(sample_t: np.ndarray, on: np.ndarray, counted: np.ndarray,
                frame_t: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Vote per scene frame: is it looked at (:func:`majority` of counted samples ``on``).

    Returns:
        ``(looked_at bool (f,), counted samples per frame int (f,), samples before the
        first frame)``.
    """
    index = frame_of_samples(sample_t, frame_t)
    before = int(np.count_nonzero(index < 0))
    keep = (index >= 0) & counted
    size = len(frame_t)
    n_on = np.bincount(index[keep], weights=on[keep].astype(np.float64), minlength=size)
    n_counted = np.bincount(index[keep], minlength=size)
    looked = (n_counted > 0) & (2 * n_on[:size] > n_counted[:size])
    return looked[:size], n_counted[:size].astype(np.int64), before


def trim(recording: Recording, start_ns: int, end_ns: int, recording_id: str) -> Recording:
    """Return the part of ``recording`` from ``start_ns`` to ``end_ns`` (inclusive), renamed."""
    gaze = (recording.gaze_t >= start_ns) & (recording.gaze_t <= end_ns)
    frames = (recording.frame_t >= start_ns) & (recording.frame_t <= end_ns)
    boxes = (recording.box_t >= start_ns) & (recording.box_t <= end_ns)
    return dataclasses.replace(
        recording, recording_id=recording_id, gaze_t=recording.gaze_t[gaze],
        gaze_xyz=recording.gaze_xyz[gaze], frame_t=recording.frame_t[frames],
        box_t=recording.box_t[boxes], boxes=recording.boxes[boxes],
        box_labels=tuple(np.asarray(recording.box_labels, dtype=object)[boxes].tolist()))


def enrichment_timeseries(source: Path, options: dict[str, Any], fmt: str,
                          what: str) -> dict[str, Recording]:
    """Check a Pupil Cloud enrichment folder and read its ``--timeseries`` export.

    ``fmt`` is the import format, ``what`` the enrichment's name (for the errors).

    Raises:
        RecordingError: the enrichment folder is missing, ``--timeseries`` is not given, or
            :func:`cloud_timeseries` fails.
    """
    if not Path(source).is_dir():
        raise RecordingError(f'{source}: {what} enrichment folder not found')
    if options.get('timeseries') is None:
        raise RecordingError(f'{fmt} needs --timeseries DIR (the timeseries export)')
    return cloud_timeseries(Path(options['timeseries']), resolution_option(options))


def cloud_timeseries(path: Path, resolution: tuple[int, int] | None) -> dict[str, Recording]:
    """Read a Pupil Cloud timeseries export: one recording folder, or a folder of them.

    Each folder holds ``gaze.csv`` and ``world_timestamps.csv`` (read by
    :func:`~gaze_object_detector.data.recording.import_pupil_cloud`). Returns the recordings
    by their Pupil Cloud recording id (the ``recording id`` column of ``gaze.csv``, else
    ``info.json``'s ``recording_id``, else the folder name).

    Raises:
        RecordingError: no such folder, no recording in it, a recording id found twice.
    """
    if not path.is_dir():
        raise RecordingError(f'{path}: timeseries export folder not found (--timeseries)')
    folders = [path] if (path / 'gaze.csv').is_file() else sorted(
        p for p in path.iterdir() if p.is_dir() and (p / 'gaze.csv').is_file())
    if not folders:
        raise RecordingError(f'{path}: no Pupil Cloud timeseries export here (a folder with '
                             'gaze.csv and world_timestamps.csv, or folders of them)')
    found: dict[str, Recording] = {}
    for folder in folders:
        recording = import_pupil_cloud(folder, resolution=resolution)
        table = read_table(folder / 'gaze.csv', [])
        cloud_id = table.text(table.rows[0], 'recording id') if table.rows else ''
        cloud_id = cloud_id or _info_id(folder / 'info.json') or folder.name
        if cloud_id in found:
            raise RecordingError(f'{folder}: recording id {cloud_id!r} is in two timeseries '
                                 'folders; give one of them')
        found[cloud_id] = recording
    return found


def _info_id(info: Path) -> str:
    if not present(info):
        return ''
    return str(read_json_object(info).get('recording_id', ''))


def valid_at(recording: Recording, sample_t: np.ndarray) -> np.ndarray:
    """Return False for samples whose timestamp is a sample the recording marks invalid.

    Samples with no exactly equal timestamp in the recording are taken as valid.
    """
    pos = np.searchsorted(recording.gaze_t, sample_t)
    pos = np.minimum(pos, max(len(recording.gaze_t) - 1, 0))
    if len(recording.gaze_t) == 0:
        return np.ones(len(sample_t), dtype=bool)
    exact = recording.gaze_t[pos] == sample_t
    return ~exact | recording.valid[pos]


@dataclasses.dataclass
class Section:
    """One enrichment section of one recording, with its mapped gaze samples.

    Attributes:
        recording: The timeseries recording, trimmed to the section's samples, no boxes.
        sample_t: Enrichment sample times (ns), sorted.
        on: Per sample: on the object (surface, face).
        counted: Per sample: counts in the vote (not marked invalid by the timeseries).
        looked_at: Per scene frame of ``recording``: looked at by majority.
    """

    recording: Recording
    sample_t: np.ndarray
    on: np.ndarray
    counted: np.ndarray
    looked_at: np.ndarray


def enrichment_sections(table: Table, on_column: str, timeseries: dict[str, Recording],
                        drops: DropCounter) -> list[Section]:
    """Split a Pupil Cloud enrichment's per-sample table into recording sections and vote.

    ``table`` has ``recording id``, ``timestamp [ns]``, ``on_column`` and optionally
    ``section id``. Each (recording, section) becomes one recording, trimmed to the span of
    its samples; its id is the timeseries recording's, with ``_<first 8 of section id>``
    appended when the recording has several sections.
    """
    keys = [(table.text(r, 'recording id'), table.text(r, 'section id')) for r in table.rows]
    times = np.array([table.time(r, 'timestamp [ns]') for r in table.rows], dtype=np.int64)
    on = np.array([table.boolean(r, on_column) for r in table.rows], dtype=bool)
    groups = list(group_by(keys))
    sections_of: dict[str, int] = {}
    for (rid, _), _ in groups:
        sections_of[rid] = sections_of.get(rid, 0) + 1
    sections: list[Section] = []
    for (rid, section), positions in groups:
        if rid not in timeseries:
            drops.add(f'enrichment samples of recording {rid!r}, which is not in the '
                      'timeseries export: left out', len(positions))
            continue
        pos = np.asarray(positions)
        pos = pos[np.argsort(times[pos], kind='stable')]
        base = timeseries[rid]
        new_id = base.recording_id
        if sections_of[rid] > 1:
            new_id = f'{new_id}_{section[:8] or "section"}'
        first = int(frame_of_samples(times[pos[:1]], base.frame_t)[0])
        start = int(base.frame_t[first]) if first >= 0 else int(times[pos[0]])
        sub = trim(base, start, int(times[pos[-1]]), new_id)
        counted = valid_at(base, times[pos])
        drops.add('enrichment samples marked not worn in the timeseries: not counted in the '
                  'looked-at vote', int(np.count_nonzero(~counted)))
        looked, _, before = vote_frames(times[pos], on[pos], counted, sub.frame_t)
        drops.add('enrichment samples before the first scene frame: belong to no frame', before)
        sections.append(Section(sub, times[pos], on[pos], counted, looked))
    if not sections:
        raise RecordingError(f'{table.path}: no samples of a recording in the timeseries '
                             f'export (enrichment recording ids {sorted({k[0] for k in keys})}'
                             f', timeseries ids {sorted(timeseries)})')
    return sections


def boxed(recording: Recording, box_t: Sequence[int], boxes: Sequence[Sequence[float]],
          labels: Sequence[str], **meta: Any) -> Recording:
    """Return a copy of ``recording`` with these boxes and ``meta`` added (not shared)."""
    return dataclasses.replace(
        recording, box_t=np.asarray(box_t, np.int64),
        boxes=np.array(boxes, np.float64).reshape(-1, 4), box_labels=tuple(labels),
        meta={**recording.meta, **meta})
