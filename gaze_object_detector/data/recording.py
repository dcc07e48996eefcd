"""The native recording layout: :class:`Recording`, its reader and its atomic writer.

Layout of a dataset (one folder per recording)::

    DATASET/<recording_id>/gaze.csv        timestamp_ns,x,y,z
    DATASET/<recording_id>/boxes.csv       timestamp_ns,x1,y1,x2,y2,label
    DATASET/<recording_id>/recording.json  {"width", "height", "subject",
                                            "scene_frames_ns" | "scene_rate_hz", ...}

``gaze.csv`` has one row per eye-camera sample: ``x``, ``y`` in scene-camera pixels
(origin top-left), ``z`` the depth in metres, empty (or ``nan``) when unknown. A sample with
empty or non-finite ``x``/``y`` is an invalid sample: it is kept, as NaN, never an error.
``boxes.csv`` has one row per scene frame with an annotated looked-at object, in pixels.
Scene frames without a row have no object. ``recording.json`` lists the scene frames'
timestamps (``scene_frames_ns``) or their rate (``scene_rate_hz``, frames then run from the
first to the last gaze sample, optionally from ``scene_start_ns``).

The rules a recording must follow are checked in one place each: the file-level ones
(regular UTF-8 files, row shapes, timestamp range) in :mod:`.readers`, the recording-level
ones (time order, boxes) in :class:`Recording`, the header's (sizes, scene frames) in
:func:`read_recording`. The README's "Native recording format" section lists them. Importers
of other formats live in :mod:`.importers`. Pure Python and NumPy; no ROS.
"""

from __future__ import annotations

from collections.abc import Iterable
import csv
import dataclasses
import json
import logging
import math
import os
from pathlib import Path
import re
from typing import Any

from gaze_object_detector._fs import atomic_dir, remove_stale_temporaries
from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.data.readers import (check_order, check_time, CsvTable,
                                               MAX_TIME_NS, present, read_json_object)
import numpy as np

GAZE_FILE = 'gaze.csv'
BOXES_FILE = 'boxes.csv'
META_FILE = 'recording.json'
GAZE_COLUMNS = ('timestamp_ns', 'x', 'y', 'z')
BOX_COLUMNS = ('timestamp_ns', 'x1', 'y1', 'x2', 'y2', 'label')
#: The files of a recording folder: a replace (``--force``) deletes nothing else.
RECORDING_FILES = (GAZE_FILE, BOXES_FILE, META_FILE)

#: Scene camera resolutions (width, height) of Pupil Labs trackers.
PUPIL_INVISIBLE_RESOLUTION = (1088, 1080)
PUPIL_NEON_RESOLUTION = (1600, 1200)

#: Largest scene width or height accepted (pixels).
MAX_SIDE_PX = 65536
#: Most scene frames a ``scene_rate_hz`` header may imply (10 million: 92 h at 30 Hz).
MAX_SCENE_FRAMES = 10_000_000
#: Range of ``scene_rate_hz`` accepted.
SCENE_RATE_RANGE_HZ = (0.01, 10000.0)
#: Fewest gaze samples of a native recording (a rate and a window need two).
MIN_GAZE_SAMPLES = 2
#: Kind of the temporary folders of :func:`write_recording` (``.<id>.<random>.rec.tmp``).
TMP_KIND = 'rec'

_ID_PATTERN = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.\-]*$')
_log = logging.getLogger(__name__)


def box_problem(boxes: np.ndarray, width: int, height: int) -> tuple[int, str] | None:
    """Apply the rule for box coordinates: ``(index, reason)`` of the first bad box, or None.

    Coordinates must be finite, with ``x1 <= x2`` and ``y1 <= y2``, and lie within
    ``[-width, 2 * width]`` (x) and ``[-height, 2 * height]`` (y): a box may reach out of the
    image (a partly visible object) but not far beyond it, which is a unit or column error.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    lo = np.array([-width, -height, -width, -height], dtype=np.float64)
    hi = -2 * lo
    finite = np.asarray(np.isfinite(boxes).all(axis=1))
    inside = finite & np.asarray((boxes >= lo).all(axis=1) & (boxes <= hi).all(axis=1))
    ordered = (boxes[:, 2] >= boxes[:, 0]) & (boxes[:, 3] >= boxes[:, 1])
    bad = np.flatnonzero(~(inside & ordered))
    if not bad.size:
        return None
    i = int(bad[0])
    if not finite[i]:
        reason = 'a missing or non-finite coordinate'
    elif not inside[i]:
        reason = (f'a coordinate outside x in [{-width}, {2 * width}], '
                  f'y in [{-height}, {2 * height}]')
    else:
        reason = 'x2 < x1 or y2 < y1'
    return i, f'box {boxes[i].tolist()} has {reason}'


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """One recording: gaze samples, scene frames and annotated boxes.

    Attributes:
        recording_id: Folder name; letters, digits, ``_ . -``.
        width: Scene camera width in pixels (at most :data:`MAX_SIDE_PX`).
        height: Scene camera height in pixels.
        subject: Who wore the tracker (used for grouped evaluation).
        gaze_t: Sample times, int64 nanoseconds, strictly increasing, shape (n,).
        gaze_xyz: float64 (n, 3): x, y pixels, z metres; NaN where invalid/unknown.
        frame_t: Scene frame times, int64 ns, strictly increasing, shape (f,).
        box_t: Times of annotated scene frames, int64 ns, strictly increasing, shape (m,);
            each is the time of a scene frame.
        boxes: float64 (m, 4): x1, y1, x2, y2 in pixels (see :func:`box_problem`).
        box_labels: Object label per box, length m.
        meta: Further fields of ``recording.json`` (kept on a round trip).
    """

    recording_id: str
    width: int
    height: int
    subject: str
    gaze_t: np.ndarray
    gaze_xyz: np.ndarray
    frame_t: np.ndarray
    box_t: np.ndarray
    boxes: np.ndarray
    box_labels: tuple[str, ...]
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        """Coerce arrays to their dtypes and check shapes, order and boxes."""
        where = f'recording {self.recording_id!r}'
        if not isinstance(self.recording_id, str) or not _ID_PATTERN.match(self.recording_id):
            raise RecordingError(
                f'{where}: invalid recording id; use letters, digits and _ . - '
                '(not starting with . or -)')
        for name in ('width', 'height'):
            value = getattr(self, name)
            if (not isinstance(value, (int, np.integer)) or isinstance(value, bool)
                    or not 0 < value <= MAX_SIDE_PX):
                raise RecordingError(f'{where}: {name} must be an integer in [1, '
                                     f'{MAX_SIDE_PX}], got {value!r}')
            object.__setattr__(self, name, int(value))
        coerce = {
            'gaze_t': np.int64, 'frame_t': np.int64, 'box_t': np.int64,
            'gaze_xyz': np.float64, 'boxes': np.float64,
        }
        for name, dtype in coerce.items():
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))
        object.__setattr__(self, 'box_labels', tuple(str(v) for v in self.box_labels))
        self._check_shapes(where)
        for name in ('gaze_t', 'frame_t', 'box_t'):
            times = getattr(self, name)
            back = np.flatnonzero(np.diff(times) <= 0)
            if back.size:
                raise RecordingError(f'{where}: {name} does not increase at index '
                                     f'{back[0] + 1} ({times[back[0] + 1]} after '
                                     f'{times[back[0]]})')
        problem = box_problem(self.boxes, self.width, self.height)
        if problem is not None:
            raise RecordingError(f'{where}: box {problem[0]}: {problem[1]}')
        orphan = np.flatnonzero(~np.isin(self.box_t, self.frame_t))
        if orphan.size:
            raise RecordingError(
                f'{where}: {orphan.size} of {len(self.box_t)} boxes are at times with no scene '
                f'frame (first: box {orphan[0]} at {self.box_t[orphan[0]]} ns); a box must '
                "carry its scene frame's timestamp")

    def _check_shapes(self, where: str) -> None:
        n, m = len(self.gaze_t), len(self.box_t)
        if self.gaze_t.ndim != 1 or self.gaze_xyz.shape != (n, 3):
            raise RecordingError(f'{where}: gaze_xyz must have shape ({n}, 3), '
                                 f'got {self.gaze_xyz.shape}')
        if self.boxes.shape != (m, 4) or len(self.box_labels) != m:
            raise RecordingError(f'{where}: boxes must have shape ({m}, 4) with {m} labels')
        if self.frame_t.ndim != 1 or self.box_t.ndim != 1:
            raise RecordingError(f'{where}: frame_t and box_t must be 1-D')

    @property
    def duration_s(self) -> float:
        """Span of the gaze samples in seconds."""
        if len(self.gaze_t) < 2:
            return 0.0
        return float(self.gaze_t[-1] - self.gaze_t[0]) / 1e9

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of samples with finite x and y."""
        return np.isfinite(self.gaze_xyz[:, 0]) & np.isfinite(self.gaze_xyz[:, 1])

    def frame_has_box(self) -> np.ndarray:
        """Boolean per scene frame: does an annotated box share its timestamp."""
        return np.isin(self.frame_t, self.box_t)


# ---------------------------------------------------------------------------- reading


def read_gaze_csv(path: Path | str, time_col: str = 'timestamp_ns',
                  x_col: str = 'x', y_col: str = 'y',
                  z_col: str | None = 'z') -> tuple[np.ndarray, np.ndarray]:
    """Read a native ``gaze.csv``: ``(t_ns int64 (n,), xyz float64 (n, 3))``, NaN if unknown.

    The ``z`` column is required (unknown depth is empty cells, never a missing column).
    Raises RecordingError: missing column, bad row or value, timestamps out of range or order.
    """
    table = CsvTable(path, [time_col, x_col, y_col] + ([z_col] if z_col else []))
    t, lines = table.times(time_col)
    check_order(t, lines, table.path, time_col)
    z = table.floats(z_col) if z_col is not None else np.full(len(t), np.nan)
    xyz = np.column_stack([table.floats(x_col), table.floats(y_col), z]).reshape(-1, 3)
    xyz[~np.isfinite(xyz)] = np.nan
    return t, xyz


def read_boxes_csv(path: Path | str, width: int = MAX_SIDE_PX, height: int = MAX_SIDE_PX
                   ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Read a native ``boxes.csv``: ``(t_ns (m,), boxes (m, 4), labels)``.

    ``width`` and ``height`` are the scene size the coordinates are checked against.

    Raises:
        RecordingError: missing column, bad row, non-numeric or missing value, a box
            breaking :func:`box_problem`'s rule, timestamps not increasing.
    """
    table = CsvTable(path, BOX_COLUMNS[:5])
    t, lines = table.times('timestamp_ns')
    boxes = np.column_stack([table.floats(c) for c in BOX_COLUMNS[1:5]]).reshape(-1, 4)
    problem = box_problem(boxes, width, height)
    if problem is not None:
        raise RecordingError(f'{table.path}:{lines[problem[0]]}: {problem[1]}')
    check_order(t, lines, table.path, 'timestamp_ns')
    labels = (tuple(text for _, text in table.column('label')) if table.has('label')
              else ('',) * len(t))
    return t, boxes, labels


def check_gaze_count(count: int, where: Path | str) -> None:
    """Apply the usable-recording rule (read and written): :data:`MIN_GAZE_SAMPLES` samples."""
    if count < MIN_GAZE_SAMPLES:
        raise RecordingError(f'{where}: {count} gaze sample(s); a recording needs at least '
                             f'{MIN_GAZE_SAMPLES} (with distinct, increasing timestamps)')


def _size(meta: dict[str, Any], key: str, meta_path: Path) -> int:
    value = meta.get(key)
    if (not isinstance(value, int) or isinstance(value, bool)
            or not 0 < value <= MAX_SIDE_PX):
        raise RecordingError(f'{meta_path}: {key!r} must be an integer in [1, {MAX_SIDE_PX}], '
                             f'got {value!r}')
    return value


def read_recording(folder: Path | str) -> Recording:
    """Read one recording folder of the native layout.

    Raises:
        RecordingError: naming the file and line of the first problem found.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f'{folder}: recording folder not found')
    meta_path = folder / META_FILE
    meta = read_json_object(meta_path)
    width, height = _size(meta, 'width', meta_path), _size(meta, 'height', meta_path)
    gaze_path = folder / GAZE_FILE
    gaze_t, gaze_xyz = read_gaze_csv(gaze_path)
    check_gaze_count(len(gaze_t), gaze_path)
    boxes_path = folder / BOXES_FILE
    if present(boxes_path):
        box_t, boxes, labels = read_boxes_csv(boxes_path, width, height)
    else:
        box_t, boxes, labels = np.zeros(0, np.int64), np.zeros((0, 4)), ()
    frame_t = _scene_frames(meta, meta_path, gaze_t)
    extra = {k: v for k, v in meta.items()
             if k not in ('width', 'height', 'subject', 'scene_frames_ns', 'recording_id')}
    try:
        return Recording(
            recording_id=folder.name, width=width, height=height,
            subject=str(meta.get('subject', folder.name)), gaze_t=gaze_t, gaze_xyz=gaze_xyz,
            frame_t=frame_t, box_t=box_t, boxes=boxes, box_labels=labels, meta=extra)
    except RecordingError as err:
        raise RecordingError(f'{folder}: {err}') from err


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _scene_frames(meta: dict[str, Any], meta_path: Path, gaze_t: np.ndarray) -> np.ndarray:
    """Scene frame times from the header: a list, or a rate bounded by MAX_SCENE_FRAMES."""
    if 'scene_frames_ns' in meta:
        frames = meta['scene_frames_ns']
        if not isinstance(frames, list) or not all(_is_int(v) for v in frames):
            raise RecordingError(f'{meta_path}: scene_frames_ns must be a list of integers')
        for i, v in enumerate(frames):
            check_time(v, f'{meta_path}: scene_frames_ns[{i}]')
        arr = np.asarray(frames, dtype=np.int64)
        back = np.flatnonzero(np.diff(arr) <= 0)
        if back.size:
            raise RecordingError(f'{meta_path}: scene_frames_ns does not increase at index '
                                 f'{back[0] + 1}')
        return arr
    rate = meta.get('scene_rate_hz')
    lo, hi = SCENE_RATE_RANGE_HZ
    if (not isinstance(rate, (int, float)) or isinstance(rate, bool)
            or not lo <= rate <= hi):
        raise RecordingError(f'{meta_path}: needs "scene_frames_ns" (list of ns) or '
                             f'"scene_rate_hz" (a number in [{lo:g}, {hi:g}]), got {rate!r}')
    start = meta.get('scene_start_ns', int(gaze_t[0]))
    if not _is_int(start):
        raise RecordingError(f'{meta_path}: scene_start_ns must be an integer (ns), got '
                             f'{start!r}')
    check_time(start, f'{meta_path}: scene_start_ns')
    period = 1e9 / float(rate)
    count = max(int((int(gaze_t[-1]) - start) // period) + 1, 0)
    if count > MAX_SCENE_FRAMES:
        raise RecordingError(
            f'{meta_path}: scene_rate_hz {rate} from scene_start_ns {start} to the last gaze '
            f'sample implies {count} scene frames; at most {MAX_SCENE_FRAMES} are allowed')
    frames = start + np.round(np.arange(count) * period).astype(np.int64)
    return frames[frames < MAX_TIME_NS]


def _hidden(path: Path) -> bool:
    return path.name.startswith('.') or path.name.endswith('~')


def list_recordings(dataset: Path | str) -> list[str]:
    """List the recording ids (sub-folders holding ``recording.json``), sorted.

    Hidden sub-folders (``.name``, e.g. a writer's temporaries) are ignored; files beside the
    recordings are ignored. Any other sub-folder without ``recording.json`` is an error that
    names it (a recording whose header is lost must not silently leave the dataset).

    Raises:
        RecordingError: no such folder, a sub-folder that is not a recording, no recordings.
    """
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise RecordingError(f'{dataset}: dataset folder not found')
    try:
        folders = sorted(p for p in dataset.iterdir() if p.is_dir() and not _hidden(p))
    except OSError as err:
        raise RecordingError(f'{dataset}: cannot list: {err.strerror}') from err
    seen: dict[str, Path] = {}
    for folder in folders:
        first = seen.setdefault(os.path.realpath(folder), folder)
        if first != folder:
            raise RecordingError(f'{folder}: is the same folder as {first} (a symbolic link); '
                                 'a recording may be in a dataset once')
        if not (folder / META_FILE).exists():
            has = [f for f in (GAZE_FILE, BOXES_FILE) if (folder / f).exists()]
            what = f'has {" and ".join(has)} but no {META_FILE}' if has else \
                f'holds no {META_FILE}'
            raise RecordingError(f'{folder}: {what}; every sub-folder of a dataset must be a '
                                 'recording (add its recording.json, or move the folder out)')
    if not folders:
        raise RecordingError(f'{dataset}: no recordings (sub-folders with {META_FILE})')
    return [p.name for p in folders]


def read_dataset(dataset: Path | str,
                 recordings: Iterable[str] | None = None) -> list[Recording]:
    """Read every recording of a dataset folder (or the named ones), sorted by id."""
    dataset = Path(dataset)
    available = list_recordings(dataset)
    wanted = available if recordings is None else list(recordings)
    unknown = [r for r in wanted if r not in available]
    if unknown:
        raise RecordingError(f'{dataset}: no recording(s) {unknown}; available: {available}')
    return [read_recording(dataset / r) for r in wanted]


# ---------------------------------------------------------------------------- writing


def _fmt(value: float) -> str:
    return repr(float(value)) if math.isfinite(value) else ''


def remove_stale(folder: Path, prefix: str, kind: str) -> list[Path]:
    """Remove the temporaries ``.<prefix>.*.<kind>.tmp`` a killed writer left; warn for each."""
    stale = remove_stale_temporaries(folder, kind, prefix)
    for path in stale:
        _log.warning('warning: removed %s, left by an interrupted earlier run', path)
    return stale


def check_writable(recording: Recording, dataset: Path | str, overwrite: bool = False) -> Path:
    """Check that ``recording`` is usable and may go to ``dataset``; return its folder.

    An existing folder needs ``overwrite`` and may hold only :data:`RECORDING_FILES`: a
    replace never deletes anything else. Raises RecordingError naming the folder.
    """
    target = Path(dataset) / recording.recording_id
    check_gaze_count(len(recording.gaze_t), f'recording {recording.recording_id!r}')
    if not (target.exists() or target.is_symlink()):
        return target
    if not overwrite:
        raise RecordingError(f'{target}: already exists (use overwrite/--force to replace it)')
    others = ['(a link or file)'] if target.is_symlink() or not target.is_dir() else \
        sorted(p.name for p in target.iterdir() if p.name not in RECORDING_FILES)
    if others:
        raise RecordingError(f'{target}: holds files that are not part of a recording '
                             f'({", ".join(others[:5])}); --force would delete them')
    return target


def write_recording(recording: Recording, dataset: Path | str, overwrite: bool = False) -> Path:
    """Write ``recording`` as ``dataset/<recording_id>/``, atomically.

    The files go to a hidden temporary folder first (``.<id>.<random>.rec.tmp``), which is
    renamed into place when complete, so a reader never sees half a recording. Temporaries of
    the same recording left by a killed earlier write are removed first, with a warning.
    Floats are written with ``repr``, so a write/read round trip is exact.

    Raises:
        RecordingError: :func:`check_writable` refuses it.
    """
    dataset = Path(dataset)
    target = dataset / recording.recording_id
    check_writable(recording, dataset, overwrite)
    remove_stale(dataset, recording.recording_id, TMP_KIND)
    with atomic_dir(target, TMP_KIND) as tmp:
        with (tmp / GAZE_FILE).open('w', encoding='utf-8', newline='') as out:
            out.write(','.join(GAZE_COLUMNS) + '\n')
            rows = (f'{t},{_fmt(x)},{_fmt(y)},{_fmt(z)}\n'
                    for t, (x, y, z) in zip(recording.gaze_t.tolist(),
                                            recording.gaze_xyz.tolist()))
            out.writelines(rows)
        with (tmp / BOXES_FILE).open('w', encoding='utf-8', newline='') as out:
            writer = csv.writer(out, lineterminator='\n')
            writer.writerow(BOX_COLUMNS)
            for t, box, label in zip(recording.box_t.tolist(), recording.boxes.tolist(),
                                     recording.box_labels):
                writer.writerow([t, *(_fmt(v) for v in box), label])
        meta = {'width': recording.width, 'height': recording.height,
                'subject': recording.subject, **recording.meta,
                'scene_frames_ns': recording.frame_t.tolist()}
        meta.pop('scene_rate_hz', None)
        meta.pop('scene_start_ns', None)
        try:
            text = json.dumps(meta, indent=1, allow_nan=False)
        except (TypeError, ValueError) as err:   # NaN/Infinity or a non-JSON value in meta
            raise RecordingError(f'{target}: recording.json would not be standard JSON: '
                                 f'{err}') from err
        (tmp / META_FILE).write_text(text + '\n', encoding='utf-8')
    return target
