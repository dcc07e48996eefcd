"""Importer of native Neon recordings, as the Companion app writes them (``neon-recording``).

Reads the recording folder through Pupil Labs' ``pupil_labs.neon_recording`` library
(imported when this format is used; a clear error if it is not installed): binocular gaze
(x, y scene pixels), the eye state (eyeball centres and optical axes of both eyes), ``worn``,
blinks and the scene frame times. ``z`` is the depth of the two visual axes' closest
approach (:mod:`gaze_object_detector.core.vergence`), NaN where the eye state gives none.
Samples with ``worn`` 0 or inside a blink are invalid (NaN), and counted. A plain Neon
recording has no labels: the imported recording has no boxes (``--boxes FILE`` adds some).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import RecordingError
from gaze_object_detector.core.ranges import SIDE_PX
from gaze_object_detector.core.vergence import vergence_z
from gaze_object_detector.data.importers.base import ImportResult
from gaze_object_detector.data.importers.box_csv import add_box_arguments, attach_boxes
from gaze_object_detector.data.importers.pupil_cloud import add_naming_arguments, safe_id
from gaze_object_detector.data.recording import PUPIL_NEON_RESOLUTION, Recording
import numpy as np

FORMAT = 'neon-recording'
SUMMARY = 'native Neon recording folder (Companion app), depth from the eye state'

#: An eye-state sample counts for a gaze sample within this time (ns): half a 200 Hz step.
MATCH_NS = 2_500_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of this format (recording naming, resolution, external boxes)."""
    add_naming_arguments(parser)
    parser.add_argument('--resolution', type=SIDE_PX, nargs=2, metavar=('W', 'H'),
                        help="scene resolution (default: the scene video's, or Neon "
                             f'{PUPIL_NEON_RESOLUTION[0]}x{PUPIL_NEON_RESOLUTION[1]} '
                             'without the video)')
    add_box_arguments(parser)


def load(source: Path, options: dict[str, Any]) -> ImportResult:
    """Import the recording folder ``source`` (options: recording_id, subject, resolution)."""
    resolution = options.get('resolution')
    result = read_neon_recording(source, recording_id=options.get('recording_id'),
                                 subject=options.get('subject'),
                                 resolution=tuple(resolution) if resolution else None)
    result.recordings[0] = attach_boxes(result.recordings[0], options, result.dropped)
    return result


def _library() -> Any:
    try:
        import pupil_labs.neon_recording as nr
    except ImportError as err:
        raise RecordingError(
            'import neon-recording needs the pupil-labs-neon-recording package (pinned in '
            'requirements-neon.txt): bash scripts/setup.sh --neon') from err
    return nr


def _stream(rec: Any, name: str) -> Any | None:
    """Return the recording's stream ``name``, or None when the recording has none."""
    try:
        return getattr(rec, name)
    except Exception:    # the library raises SensorError, AttributeError, OSError for a gap
        return None


def eye_state_depth(eyeball: Any, gaze_t: np.ndarray) -> np.ndarray:
    """Return the vergence depth (m) at each gaze time from the library's eyeball stream.

    Each gaze sample takes the nearest eye-state sample within :data:`MATCH_NS`; NaN
    without one.
    """
    z_eye = vergence_z(np.asarray(eyeball.center_left),
                       np.asarray(eyeball.optical_axis_left),
                       np.asarray(eyeball.center_right),
                       np.asarray(eyeball.optical_axis_right))
    eye_t = np.asarray(eyeball.time, dtype=np.int64)
    if len(eye_t) == 0:
        return np.full(len(gaze_t), np.nan)
    j = np.searchsorted(eye_t, gaze_t)
    lo, hi = np.clip(j - 1, 0, len(eye_t) - 1), np.clip(j, 0, len(eye_t) - 1)
    i = np.where(np.abs(eye_t[lo] - gaze_t) <= np.abs(eye_t[hi] - gaze_t), lo, hi)
    return np.where(np.abs(eye_t[i] - gaze_t) <= MATCH_NS, z_eye[i], np.nan)


def _scene(rec: Any, folder: Path) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Return the scene frame times and resolution (None without the video)."""
    scene = _stream(rec, 'scene')
    if scene is not None:
        return np.asarray(scene.time, dtype=np.int64), (int(scene.width), int(scene.height))
    from pupil_labs.neon_recording.utils import load_multipart_timestamps

    # Without the video (the library opens it to read the frame times), the frame times
    # are the scene stream's .time files, read by the library's own reader.
    parts = sorted(folder.glob('Neon Scene Camera v1 ps*.time'),
                   key=lambda p: int('0' + ''.join(c for c in p.stem.rsplit(' ps', 1)[-1]
                                                   if c.isdigit())))
    if not parts:
        raise RecordingError(f'{folder}: no scene camera stream (no "Neon Scene Camera v1 '
                             'ps*.time"): not a Neon recording folder?')
    return np.asarray(load_multipart_timestamps(parts), np.int64), None


def read_neon_recording(folder: Path | str, recording_id: str | None = None,
                        subject: str | None = None,
                        resolution: tuple[int, int] | None = None) -> ImportResult:
    """Import a native Neon recording folder as one Recording (see the module docstring).

    Raises:
        RecordingError: not a folder, the library missing, no gaze or no scene stream.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f'{folder}: recording folder not found')
    nr = _library()
    try:
        rec = nr.open(folder)
        info = dict(rec.info)
    except Exception as err:
        raise RecordingError(f'{folder}: not a readable Neon recording ({err})') from err
    gaze = _stream(rec, 'gaze')
    if gaze is None or len(gaze.time) < 2:
        raise RecordingError(f'{folder}: no gaze stream (gaze ps*.raw / gaze_200hz.raw)')
    t = np.asarray(gaze.time, dtype=np.int64)
    if not (np.diff(t) > 0).all():
        raise RecordingError(f'{folder}: gaze timestamps do not strictly increase')
    dropped: list[str] = []
    xyz = np.column_stack([np.asarray(gaze.point, dtype=np.float64),
                           np.full(len(t), np.nan)])
    eyeball = _stream(rec, 'eyeball')
    if eyeball is None:
        dropped.append(f'{len(t)} gaze sample(s) without eye state: z is NaN (2D only)')
    else:
        xyz[:, 2] = eye_state_depth(eyeball, t)
    _invalidate(rec, folder, t, xyz, dropped)
    frames, size = _scene(rec, folder)
    width, height = resolution or size or PUPIL_NEON_RESOLUTION
    wearer = _stream(rec, 'wearer') or {}
    rid = recording_id or safe_id(str(info.get('recording_id') or folder.name))
    meta = {'source': 'neon_recording', 'source_path': str(folder),
            'depth': 'eye-state vergence (core/vergence.py)' if eyeball is not None else 'none',
            'start_time_ns': int(info.get('start_time') or 0),
            'wearer_ied_mm': info.get('wearer_ied')}
    recording = Recording(
        recording_id=rid, width=int(width), height=int(height),
        subject=subject or str(wearer.get('name') or info.get('wearer_id') or rid),
        gaze_t=t, gaze_xyz=xyz, frame_t=frames, box_t=np.zeros(0, np.int64),
        boxes=np.zeros((0, 4)), box_labels=(), meta=meta)
    return ImportResult([recording], dropped)


def _invalidate(rec: Any, folder: Path, t: np.ndarray, xyz: np.ndarray,
                dropped: list[str]) -> None:
    """Blank samples not worn or inside a blink (in place), one ``dropped`` line each."""
    worn = _stream(rec, 'worn')
    if worn is not None and len(worn.time):
        on = np.asarray(worn.worn, dtype=np.float64)
        wt = np.asarray(worn.time, dtype=np.int64)
        k = np.clip(np.searchsorted(wt, t, side='right') - 1, 0, len(wt) - 1)
        off = on[k] == 0
        count = int((off & np.isfinite(xyz[:, 0])).sum())
        xyz[off] = np.nan
        if count:
            dropped.append(f'{count} gaze sample(s) with worn = 0: kept as invalid samples')
    blinks = _stream(rec, 'blinks')
    if blinks is not None and len(blinks.time):
        inside = np.zeros(len(t), bool)
        for lo, hi in zip(np.asarray(blinks.start_time), np.asarray(blinks.stop_time)):
            inside |= (t >= lo) & (t <= hi)
        count = int((inside & np.isfinite(xyz[:, 0])).sum())
        xyz[inside] = np.nan
        if count:
            dropped.append(f'{count} gaze sample(s) in {len(blinks.time)} blink(s): kept as '
                           'invalid samples')
