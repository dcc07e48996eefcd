"""Rosbag2 bags of recordings: convert, read back, replay.

The only module that imports ``rosbags``. A recording becomes one rosbag2 bag (format
version 9, as ROS 2 Jazzy writes it; storage ``mcap`` or ``sqlite3``) at
``OUT/<recording_id>/`` with three topics:

- ``/gaze`` (``geometry_msgs/msg/PointStamped``, frame ``scene_camera``): one message per
  gaze sample, stamped (header and bag time) with the sample time; ``x``, ``y`` in scene
  pixels, ``z`` depth in metres; invalid samples are kept, as NaN.
- ``/gaze_object/ground_truth/detected`` (``std_msgs/msg/Bool``): one per scene frame, at
  the frame time, true when an annotated box shares the frame's timestamp.
- ``/gaze_object/ground_truth/bbox`` (``geometry_msgs/msg/PolygonStamped``): one per
  annotated box, at its time; corners (x1, y1), (x2, y1), (x2, y2), (x1, y2) in pixels.

What the topics cannot hold (recording id, width, height, subject, box labels, further
metadata; exact float64 box corners when float32 ``Point32`` would round them) is stored
as JSON in the bag's ``custom_data`` (key :data:`CUSTOM_KEY`), so bag -> native layout
round trips exactly (:func:`read_bag_recording`). A bag is written into a hidden
temporary sibling folder and renamed into place when closed: an interrupted conversion
never leaves a complete-looking bag.

Replay lives in :mod:`gaze_object_detector.ros.bag_player` (rclpy); it reads bags through
:func:`open_reader`. This module never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from functools import lru_cache
import os
from pathlib import Path
import sqlite3
import struct
import sys
from typing import Any, Literal

from gaze_object_detector._fs import check_output
from gaze_object_detector.bags import custom, files
from gaze_object_detector.bags.custom import CUSTOM_KEY
from gaze_object_detector.core.errors import BagError, RecordingError
from gaze_object_detector.data import recording as rec_mod
from gaze_object_detector.data.recording import Recording
import numpy as np
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer, WriterError
from rosbags.typesys import get_typestore, Stores

GAZE_TOPIC = '/gaze'
GT_DETECTED_TOPIC = '/gaze_object/ground_truth/detected'
GT_BBOX_TOPIC = '/gaze_object/ground_truth/bbox'
FRAME_ID = 'scene_camera'
BAG_VERSION: Literal[9] = 9
STORAGES = ('mcap', 'sqlite3')
POINT_STAMPED = 'geometry_msgs/msg/PointStamped'
BOOL = 'std_msgs/msg/Bool'
POLYGON_STAMPED = 'geometry_msgs/msg/PolygonStamped'
_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_INFINITE = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE, as Jazzy records it
_CHUNK = 5000  # messages between progress updates
#: What a write to a full, read-only or vanished disk raises (sqlite3: OperationalError).
_WRITE_ERRORS = (WriterError, OSError, sqlite3.Error)


def _recorded_qos(depth: int) -> Qos:
    """Return a reliable, volatile, keep-last offer (what Jazzy records by default)."""
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


#: Topic -> (message type, recorded QoS).
TOPICS: dict[str, tuple[str, Qos]] = {
    GAZE_TOPIC: (POINT_STAMPED, _recorded_qos(100)),
    GT_DETECTED_TOPIC: (BOOL, _recorded_qos(10)),
    GT_BBOX_TOPIC: (POLYGON_STAMPED, _recorded_qos(10)),
}


@lru_cache(maxsize=1)
def typestore() -> Any:
    """Return the ROS 2 Jazzy typestore of rosbags (cached)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _stamp(t_ns: int, where: str) -> Any:
    if not 0 <= t_ns < 2**31 * 10**9:
        raise BagError(f'{where}: timestamp {t_ns} ns is outside what a rosbag2 bag and a '
                       'builtin_interfaces/Time can hold (0 <= t < 2^31 s)')
    return typestore().types['builtin_interfaces/msg/Time'](t_ns // 10**9, t_ns % 10**9)


def header_stamp_ns(raw: bytes) -> int:
    """Return the header stamp (ns) of a little-endian CDR message starting with a Header."""
    sec, nsec = struct.unpack_from('<iI', raw, 4)
    return sec * 10**9 + nsec


# ---------------------------------------------------------------------------- writing


def _events(rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, kind 0 gaze / 1 frame / 2 box, index) of every message, in time order."""
    times = np.concatenate([rec.gaze_t, rec.frame_t, rec.box_t])
    kinds = np.concatenate([np.zeros(len(rec.gaze_t), np.int8), np.ones(len(rec.frame_t),
                            np.int8), np.full(len(rec.box_t), 2, np.int8)])
    index = np.concatenate([np.arange(len(rec.gaze_t)), np.arange(len(rec.frame_t)),
                            np.arange(len(rec.box_t))])
    order = np.lexsort((kinds, times))
    return times[order], kinds[order], index[order]


def _write_messages(writer: Writer, rec: Recording,
                    progress: Callable[[int], None] | None) -> None:
    store = typestore()
    types = store.types
    conns = {topic: writer.add_connection(topic, msgtype, typestore=store,
                                          offered_qos_profiles=[qos])
             for topic, (msgtype, qos) in TOPICS.items()}
    header, point, point32 = (types['std_msgs/msg/Header'], types['geometry_msgs/msg/Point'],
                              types['geometry_msgs/msg/Point32'])
    gaze_cls, bool_cls = types[POINT_STAMPED], types[BOOL]
    poly_cls, polygon = types[POLYGON_STAMPED], types['geometry_msgs/msg/Polygon']
    serialize = store.serialize_cdr
    has_box = rec.frame_has_box()
    xyz = rec.gaze_xyz.tolist()
    boxes = rec.boxes.tolist()
    where = f'recording {rec.recording_id!r}'
    times, kinds, index = _events(rec)
    if len(times) and times[0] < 0:
        _stamp(int(times[0]), where)
    conn_gaze, conn_det, conn_box = conns[GAZE_TOPIC], conns[GT_DETECTED_TOPIC], conns[
        GT_BBOX_TOPIC]
    done = 0
    for t, kind, i in zip(times.tolist(), kinds.tolist(), index.tolist()):
        if kind == 0:
            x, y, z = xyz[i]
            data = serialize(gaze_cls(header(_stamp(t, where), FRAME_ID), point(x, y, z)),
                             POINT_STAMPED)
            writer.write(conn_gaze, t, data)
        elif kind == 1:
            writer.write(conn_det, t, serialize(bool_cls(bool(has_box[i])), BOOL))
        else:
            x1, y1, x2, y2 = boxes[i]
            corners = [point32(x1, y1, 0.0), point32(x2, y1, 0.0), point32(x2, y2, 0.0),
                       point32(x1, y2, 0.0)]
            msg = poly_cls(header(_stamp(t, where), FRAME_ID), polygon(corners))
            writer.write(conn_box, t, serialize(msg, POLYGON_STAMPED))
        done += 1
        if progress is not None and done % _CHUNK == 0:
            progress(_CHUNK)
    if progress is not None and done % _CHUNK:
        progress(done % _CHUNK)


def message_count(rec: Recording) -> int:
    """Return the number of messages the bag of ``rec`` holds."""
    return len(rec.gaze_t) + len(rec.frame_t) + len(rec.box_t)


def write_bag(rec: Recording, out: Path | str, storage: str = 'mcap', force: bool = False,
              progress: Callable[[int], None] | None = None) -> Path:
    """Write ``rec`` as the bag ``out/<recording_id>/``, atomically.

    Args:
        rec: The recording.
        out: Folder that receives the bag folder.
        storage: ``'mcap'`` or ``'sqlite3'``.
        force: Replace an existing bag of that name.
        progress: Called with the number of messages written since the last call.

    Raises:
        BagError: unknown storage, the bag exists (without ``force``), a timestamp that
            cannot be stored, or a write failure.
    """
    with files.Staging(Path(out)) as staging:
        return _stage_bag(rec, staging, storage, force, progress)


def _stage_bag(rec: Recording, staging: files.Staging, storage: str, force: bool,
               progress: Callable[[int], None] | None) -> Path:
    """Write the bag of ``rec`` into ``staging``; it moves into place when staging commits."""
    if storage not in _PLUGINS:
        raise BagError(f'storage {storage!r} is not supported; use one of {list(STORAGES)}')
    out = staging.out
    target = out / rec.recording_id
    if target.exists() and not force:
        raise BagError(f'{target}: already exists (use force/--force to replace it)')
    files.remove_stale(out, rec.recording_id)
    tmp = staging.folder(rec.recording_id)
    try:
        writer = Writer(tmp / rec.recording_id, version=BAG_VERSION,
                        storage_plugin=_PLUGINS[storage])
        writer.set_custom_data(CUSTOM_KEY, custom.encode(
            rec.recording_id, rec.width, rec.height, rec.subject, rec.box_labels, rec.meta,
            rec.boxes))
        with writer:
            _write_messages(writer, rec, progress)
    except _WRITE_ERRORS as err:
        raise BagError(f'{target}: cannot write the bag of recording {rec.recording_id!r}: '
                       f'{getattr(err, "strerror", None) or err}') from err
    staging.add(tmp / rec.recording_id, target)
    return target


def convert_recordings(recordings: Iterable[Recording], out: Path | str, storage: str = 'mcap',
                       force: bool = False, progress: bool = True,
                       on_progress: Callable[[str, int], None] | None = None,
                       total: int | None = None) -> list[Path]:
    """Write one bag per recording into ``out``; see :func:`write_bag`.

    All or nothing (:class:`~gaze_object_detector.bags.files.Staging`): the bags are moved
    into place together once every one is written, so a failed or interrupted run leaves
    ``out`` as it was and a re-run needs no ``--force``. Existing bags are refused before
    anything is written (unless ``force``) when ``recordings`` is a sequence.
    ``on_progress(recording_id, n_new_messages)`` is called while writing (an exception
    raised there aborts the conversion cleanly).
    """
    out = Path(out)
    if isinstance(recordings, Sequence):
        existing = [str(out / r.recording_id) for r in recordings
                    if (out / r.recording_id).exists()]
        if existing and not force:
            raise BagError(f'{existing[0]}: already exists (use force/--force to replace '
                           f'it); {len(existing)} of {len(recordings)} bags exist')
        if total is None:
            total = sum(message_count(r) for r in recordings)
    from tqdm import tqdm

    paths: list[Path] = []
    with files.Staging(out) as staging, tqdm(total=total, unit='msg', unit_scale=True,
                                             disable=not progress, desc='convert',
                                             file=sys.stderr) as bar:
        for rec in recordings:
            bar.set_postfix_str(rec.recording_id)

            def hook(n: int, rid: str = rec.recording_id) -> None:
                bar.update(n)
                if on_progress is not None:
                    on_progress(rid, n)
            paths.append(_stage_bag(rec, staging, storage, force, hook))
    return paths


def convert_dataset(dataset: Path | str, out: Path | str, storage: str = 'mcap',
                    recordings: Iterable[str] | None = None, force: bool = False,
                    progress: bool = True) -> list[Path]:
    """Convert a dataset in the native layout into one bag per recording.

    Raises:
        RecordingError: the dataset cannot be read.
        BagError: a bag exists (without ``force``) or cannot be written.
    """
    return convert_recordings(rec_mod.read_dataset(dataset, recordings), out, storage=storage,
                              force=force, progress=progress)


# ---------------------------------------------------------------------------- reading


def find_bags(path: Path | str) -> list[Path]:
    """``path`` if it is a bag folder (holds ``metadata.yaml``), else its bag sub-folders.

    Raises:
        BagError: no bag there.
    """
    path = Path(path)
    if os.path.lexists(path / 'metadata.yaml'):
        return [path]
    if path.is_dir():
        bags = sorted(p for p in path.iterdir()
                      if not p.name.startswith('.') and os.path.lexists(p / 'metadata.yaml'))
        if bags:
            return bags
    raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml) nor a folder of bags')


def open_reader(path: Path) -> Reader:
    """Open a bag folder with rosbags (the caller closes it); BagError if it is not one.

    ``metadata.yaml`` and the data files it lists must be regular files (a FIFO would block
    for ever); whatever rosbags raises on a damaged file (``struct.error``, ``MemoryError``,
    ``OverflowError``, ...) becomes one BagError naming the bag.
    """
    if not os.path.lexists(path / 'metadata.yaml'):
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml)')
    files.check_regular(path / 'metadata.yaml', 'bag metadata')
    data = files.listed_data_files(path)
    for name in data:
        files.check_regular(name, 'bag data file')
    reader = Reader(path)
    try:
        reader.open()
    except Exception as err:  # noqa: B902 - rosbags raises assorted errors on bad data
        damaged = ' or '.join(['metadata.yaml', *(p.name for p in data)])
        raise BagError(f'{path}: cannot open the bag, {damaged} is damaged: '
                       f'{files.error_name(err)}: {str(err)[:200]}') from err
    return reader


def _custom(reader: Reader) -> dict[str, str]:
    metadata = getattr(reader.storage, 'metadata', None)
    return dict(getattr(metadata, 'custom', None) or {})


def _decode_gaze(raws: list[bytes], path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Header stamps and points of PointStamped messages (bulk path for our layout)."""
    n = len(raws)
    template = len(raws[0]) if raws else 0
    fixed = typestore().serialize_cdr(
        typestore().types[POINT_STAMPED](
            typestore().types['std_msgs/msg/Header'](_stamp(0, ''), FRAME_ID),
            typestore().types['geometry_msgs/msg/Point'](0.0, 0.0, 0.0)), POINT_STAMPED)
    if n and template == len(fixed) and all(len(r) == template for r in raws):
        buf = np.frombuffer(b''.join(raws), np.uint8).reshape(n, template)
        if (buf[:, 12:template - 24] == np.frombuffer(bytes(fixed[12:-24]), np.uint8)).all() \
                and (buf[:, :4] == np.frombuffer(bytes(fixed[:4]), np.uint8)).all():
            sec = buf[:, 4:8].copy().view('<i4').ravel().astype(np.int64)
            nsec = buf[:, 8:12].copy().view('<u4').ravel().astype(np.int64)
            xyz = buf[:, template - 24:].copy().view('<f8').reshape(n, 3).astype(np.float64)
            return sec * 10**9 + nsec, xyz
    t = np.zeros(n, np.int64)
    xyz = np.zeros((n, 3))
    for i, raw in enumerate(raws):
        try:
            msg = typestore().deserialize_cdr(raw, POINT_STAMPED)
        except Exception as err:  # noqa: BLE001 - rosbags raises assorted errors
            raise BagError(f'{path}: {GAZE_TOPIC} message {i} cannot be decoded: {err}') \
                from err
        t[i] = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        xyz[i] = (msg.point.x, msg.point.y, msg.point.z)
    return t, xyz


def _decode_boxes(raws: list[bytes], path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Header stamps and (x1, y1, x2, y2) of our 4-corner PolygonStamped boxes."""
    box_t = np.zeros(len(raws), np.int64)
    boxes = np.zeros((len(raws), 4))
    for i, raw in enumerate(raws):
        try:
            msg = typestore().deserialize_cdr(raw, POLYGON_STAMPED)
        except Exception as err:  # noqa: B902 - rosbags raises assorted errors
            raise BagError(f'{path}: {GT_BBOX_TOPIC} message {i} cannot be decoded: {err}') \
                from err
        p = msg.polygon.points
        if len(p) != 4:
            raise BagError(f'{path}: {GT_BBOX_TOPIC} message {i} has {len(p)} point(s); a box '
                           'is 4 corners (x1, y1), (x2, y1), (x2, y2), (x1, y2)')
        box_t[i] = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        boxes[i] = (p[0].x, p[0].y, p[2].x, p[2].y)
    return box_t, boxes


def _recording_info(reader: Reader, path: Path) -> dict[str, Any]:
    info = _custom(reader).get(CUSTOM_KEY)
    if info is None:
        raise BagError(f'{path}: no {CUSTOM_KEY!r} custom data; was it written by '
                       '`gaze-object-detector convert`?')
    return custom.decode(info, path)


def bag_recording_info(path: Path | str) -> dict[str, Any] | None:
    """Return the recording fields a bag of this package stores (None for other bags)."""
    path = Path(path)
    reader = open_reader(path)
    try:
        return _recording_info(reader, path) if CUSTOM_KEY in _custom(reader) else None
    finally:
        reader.close()


def read_bag_recording(path: Path | str) -> Recording:
    """Rebuild the :class:`Recording` a bag was converted from (bag -> native layout).

    Gaze times are the header stamps of ``/gaze``; scene frames the times of the
    ground-truth ``detected`` messages; boxes the ground-truth ``bbox`` polygons.

    Raises:
        BagError: not a bag of this package (missing topics or custom data).
    """
    path = Path(path)
    reader = open_reader(path)
    try:
        meta = _recording_info(reader, path)
        raws: dict[str, list[bytes]] = {t: [] for t in TOPICS}
        stamps: dict[str, list[int]] = {t: [] for t in TOPICS}
        wanted = [c for c in reader.connections if c.topic in TOPICS]
        for conn in wanted:
            if conn.msgtype != TOPICS[conn.topic][0]:
                raise BagError(f'{path}: topic {conn.topic} has type {conn.msgtype}, '
                               f'expected {TOPICS[conn.topic][0]}')
        try:
            for conn, t, raw in reader.messages(connections=wanted):
                raws[conn.topic].append(bytes(raw))
                stamps[conn.topic].append(t)
        except Exception as err:  # noqa: B902 - rosbags raises assorted errors on bad data
            raise BagError(f'{path}: cannot read the bag: {files.error_name(err)}: '
                           f'{str(err)[:200]}') from err
        files.check_counts(path, {c.topic: len(raws[c.topic]) for c in wanted}, wanted)
    finally:
        reader.close()
    gaze_t, gaze_xyz = _decode_gaze(raws[GAZE_TOPIC], path)
    frame_t = np.asarray(stamps[GT_DETECTED_TOPIC], np.int64)
    box_t, boxes = _decode_boxes(raws[GT_BBOX_TOPIC], path)
    exact = custom.boxes_exact(meta, len(box_t), path)
    labels = custom.box_labels(meta, len(box_t), path)
    try:
        return Recording(
            recording_id=meta['recording_id'], width=meta['width'], height=meta['height'],
            subject=meta['subject'], gaze_t=gaze_t, gaze_xyz=gaze_xyz, frame_t=frame_t,
            box_t=box_t, boxes=boxes if exact is None else exact, box_labels=labels,
            meta=meta.get('meta', {}))
    except (RecordingError, KeyError, TypeError, ValueError) as err:
        raise BagError(f'{path}: custom data and topics do not form a recording: {err}') \
            from err


def bags_to_dataset(bags: Path | str, dataset: Path | str, force: bool = False) -> list[Path]:
    """Write the recordings of a bag (or a folder of bags) into a native-layout dataset.

    All or nothing, as :func:`convert_recordings`: a bag that cannot be read or a write
    failure leaves ``dataset`` as it was.

    Raises:
        OutputError: ``dataset`` equals, contains or lies inside ``bags``.
        BagError: a bag cannot be read, or a recording cannot be written (disk full,
            read-only).
        RecordingError: a recording exists (without ``force``).
    """
    dataset = Path(dataset)
    check_output(dataset, [bags], force=True, what='dataset')
    paths = find_bags(bags)
    written: list[Path] = []
    with files.Staging(dataset, kind='rec') as staging:
        for path in paths:
            rec = read_bag_recording(path)
            target = dataset / rec.recording_id
            if target.exists() and not force:
                raise RecordingError(f'{target}: already exists (use overwrite/--force to '
                                     'replace it)')
            tmp = staging.folder(rec.recording_id)
            try:
                rec_mod.write_recording(rec, tmp)
            except (OSError, sqlite3.Error) as err:
                raise BagError(f'{path}: cannot write recording {rec.recording_id!r} into '
                               f'{dataset}: {getattr(err, "strerror", None) or err}') from err
            staging.add(tmp / rec.recording_id, target)
            written.append(target)
    return written
