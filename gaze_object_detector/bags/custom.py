"""The JSON a bag of this package carries in its ``custom_data`` (what the topics cannot hold).

Key :data:`CUSTOM_KEY`: recording id, width, height, subject, the box labels run-length
encoded (``box_labels_rle``), further metadata and, when float32 ``Point32`` would round
them, the exact float64 box corners (``boxes_exact``). Reading validates every field
against the bag's topics before anything is allocated, so a crafted bag is a
:class:`~gaze_object_detector.core.errors.BagError` naming the bag, the key and the
problem, never a crash or a huge allocation.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
import math
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import BagError
from gaze_object_detector.core.ranges import SIDE_PX
import numpy as np

CUSTOM_KEY = 'gaze_object_detector.recording'


def _rle(labels: Sequence[str]) -> list[list[Any]]:
    runs: list[list[Any]] = []
    for label in labels:
        if runs and runs[-1][0] == label:
            runs[-1][1] += 1
        else:
            runs.append([label, 1])
    return runs


def encode(recording_id: str, width: int, height: int, subject: str, labels: Sequence[str],
           meta: dict[str, Any], boxes: np.ndarray) -> str:
    """Return the custom-data JSON of a recording (``boxes_exact`` only when needed)."""
    data: dict[str, Any] = {
        'format': 1, 'recording_id': recording_id, 'width': width, 'height': height,
        'subject': subject, 'box_labels_rle': _rle(labels), 'meta': meta,
    }
    if not np.array_equal(boxes.astype(np.float32).astype(np.float64), boxes):
        data['boxes_exact'] = boxes.tolist()
    return json.dumps(data, separators=(',', ':'), allow_nan=False)


def decode(text: str, path: Path) -> dict[str, Any]:
    """Parse and check the custom-data JSON of the bag at ``path``: the one reader of it.

    ``replay --scene-video``, ``demo`` and ``convert --from bag`` all read the bag's stored
    recording fields here: ``recording_id`` and ``subject`` strings, ``width`` and ``height``
    integers in ``core.ranges.SIDE_PX``.

    Raises:
        BagError: not JSON, not an object, or a field missing or out of range (named).
    """
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as err:
        raise BagError(f'{path}: custom data {CUSTOM_KEY!r} is not JSON: {err}') from err
    if not isinstance(meta, dict):
        raise BagError(f'{path}: custom data {CUSTOM_KEY!r} is not a JSON object')
    for key in ('recording_id', 'subject'):
        if not isinstance(meta.get(key), str):
            raise _bad(path, key, 'missing' if key not in meta else
                       f'{str(meta[key])[:40]!r} is not a string')
    for key in ('width', 'height'):
        if key not in meta:
            raise _bad(path, key, 'missing (the scene size in pixels)')
        if not SIDE_PX.allows(meta[key]):
            raise _bad(path, key, f'{str(meta[key])[:40]} is not {SIDE_PX.describe()}')
    return meta


def _bad(path: Path, key: str, problem: str) -> BagError:
    return BagError(f'{path}: custom data {CUSTOM_KEY!r} key {key!r}: {problem}')


def box_labels(meta: dict[str, Any], n_boxes: int, path: Path) -> tuple[str, ...]:
    """Return the labels of ``box_labels_rle``: runs ``[label, count]`` summing to ``n_boxes``.

    The counts are checked before the labels are expanded, so the allocation is bounded by
    the number of box messages in the bag.
    """
    runs = meta.get('box_labels_rle', [])
    if not isinstance(runs, list):
        raise _bad(path, 'box_labels_rle', f'expected a list of [label, count], got '
                                           f'{type(runs).__name__}')
    total = 0
    for i, run in enumerate(runs):
        if not (isinstance(run, list) and len(run) == 2 and isinstance(run[0], str)
                and isinstance(run[1], int) and not isinstance(run[1], bool)
                and run[1] >= 1):
            raise _bad(path, 'box_labels_rle', f'run {i} is {str(run)[:60]}; expected '
                                               '[label, count >= 1]')
        total += run[1]
        if total > n_boxes:
            raise _bad(path, 'box_labels_rle', f'the runs count more than {n_boxes} labels '
                                               f'(run {i} has count {run[1]}); the bag has '
                                               f'{n_boxes} box message(s)')
    if total != n_boxes:
        raise _bad(path, 'box_labels_rle', f'the runs count {total} labels; the bag has '
                                           f'{n_boxes} box message(s)')
    return tuple(label for label, count in runs for _ in range(count))


def boxes_exact(meta: dict[str, Any], n_boxes: int, path: Path) -> np.ndarray | None:
    """Return the exact boxes of ``boxes_exact`` (None without it): ``n_boxes`` x 4 finite."""
    if 'boxes_exact' not in meta:
        return None
    rows = meta['boxes_exact']
    if not isinstance(rows, list) or len(rows) != n_boxes:
        size = len(rows) if isinstance(rows, list) else type(rows).__name__
        raise _bad(path, 'boxes_exact', f'expected a list of {n_boxes} boxes (one per box '
                                        f'message), got {size}')
    for i, row in enumerate(rows):
        if not (isinstance(row, list) and len(row) == 4 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in row)):
            raise _bad(path, 'boxes_exact', f'box {i} is {str(row)[:60]}; expected 4 '
                                            'finite numbers x1, y1, x2, y2')
    return np.asarray(rows, np.float64).reshape(n_boxes, 4)
