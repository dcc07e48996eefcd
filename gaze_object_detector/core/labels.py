"""The paper's window labels: object present, and the box to regress.

A window spans ``[t_first, t_end]`` (its oldest sample's time, the scene frame's time).
It is class 1 iff some annotated scene frame has ``t_first < time <= t_end``. Its
regression target is the box of the annotated frame nearest the window's central time
``(t_first + t_end) / 2`` (ties: the earlier frame), as centre x, centre y, width and
height divided by the scene width/height. :class:`LabelledWindows` is the one type that
carries windows with their labels (training, evaluation, the features file). Pure NumPy.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
from pathlib import Path
from typing import Any, Protocol

from gaze_object_detector._fs import atomic_file
from gaze_object_detector.core.errors import FeatureConfigError
from gaze_object_detector.core.heatmap import FeatureConfig, featurize_arrays
from gaze_object_detector.core.sparse import Csr, RowSelection
import numpy as np
from numpy.typing import ArrayLike, NDArray


class Recording(Protocol):
    """What labelling reads of a recording (``data.recording.Recording`` has it all)."""

    @property
    def recording_id(self) -> str:
        """Recording id."""
    @property
    def subject(self) -> str:
        """Subject id."""
    @property
    def width(self) -> int:
        """Scene image width in pixels."""
    @property
    def height(self) -> int:
        """Scene image height in pixels."""
    @property
    def gaze_t(self) -> NDArray[np.int64]:
        """Sample times (ns)."""
    @property
    def gaze_xyz(self) -> NDArray[np.float64]:
        """Samples x, y (px), z (m)."""
    @property
    def frame_t(self) -> NDArray[np.int64]:
        """Scene frame times (ns)."""
    @property
    def box_t(self) -> NDArray[np.int64]:
        """Times of the annotated frames (ns)."""
    @property
    def boxes(self) -> NDArray[np.float64]:
        """Boxes x1, y1, x2, y2 (px)."""
    @property
    def meta(self) -> dict[str, Any]:
        """Further ``recording.json`` fields (``protocol``, ``scenario``)."""


def boxes_to_cxcywh(boxes: ArrayLike, width: int, height: int) -> NDArray[np.float64]:
    """``(x1, y1, x2, y2)`` pixels to normalised ``(cx, cy, w, h)``."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = np.empty_like(boxes)
    out[:, 0] = (boxes[:, 0] + boxes[:, 2]) / 2.0 / width
    out[:, 1] = (boxes[:, 1] + boxes[:, 3]) / 2.0 / height
    out[:, 2] = (boxes[:, 2] - boxes[:, 0]) / width
    out[:, 3] = (boxes[:, 3] - boxes[:, 1]) / height
    return out


def cxcywh_to_boxes(norm: ArrayLike, width: int, height: int,
                    clamp: bool = True) -> NDArray[np.float64]:
    """Normalised ``(cx, cy, w, h)`` to ``(x1, y1, x2, y2)`` pixels, clamped to the image."""
    norm = np.asarray(norm, dtype=np.float64).reshape(-1, 4)
    half_w = np.abs(norm[:, 2]) * width / 2.0
    half_h = np.abs(norm[:, 3]) * height / 2.0
    cx, cy = norm[:, 0] * width, norm[:, 1] * height
    out = np.stack([cx - half_w, cy - half_h, cx + half_w, cy + half_h], axis=1)
    if clamp:
        out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0.0, float(width))
        out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0.0, float(height))
    return out


def window_labels(t_first: ArrayLike, t_end: ArrayLike, box_t: ArrayLike, boxes: ArrayLike,
                  width: int, height: int) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Label windows as in the paper.

    Args:
        t_first: Oldest sample time per window (ns).
        t_end: Scene frame time per window (ns).
        box_t: Annotated scene frame times (ns), sorted.
        boxes: ``(m, 4)`` pixel boxes of those frames.
        width: Scene width (normalises x and w).
        height: Scene height (normalises y and h).

    Returns:
        ``(label int8 (n,), box float64 (n, 4))``: box is the normalised centre x, centre y,
        width, height of the nearest annotated frame within the window, NaN where label is 0.
    """
    t_first = np.asarray(t_first, dtype=np.int64)
    t_end = np.asarray(t_end, dtype=np.int64)
    box_t = np.asarray(box_t, dtype=np.int64)
    lo = np.searchsorted(box_t, t_first, side='right')   # first box with time > t_first
    hi = np.searchsorted(box_t, t_end, side='right')     # one past the last box <= t_end
    label = (hi > lo).astype(np.int8)
    target = np.full((len(t_end), 4), np.nan)
    has = np.flatnonzero(label)
    if has.size:
        norm = boxes_to_cxcywh(boxes, width, height)
        # Central time, doubled to stay in integers: 2c = t_first + t_end.
        c2 = t_first[has] + t_end[has]
        j = np.searchsorted(2 * box_t, c2, side='left')  # first box with 2t >= 2c
        j = np.clip(j, lo[has], hi[has] - 1)
        prev = np.clip(j - 1, lo[has], hi[has] - 1)
        d_j = np.abs(2 * box_t[j] - c2)
        d_prev = np.abs(2 * box_t[prev] - c2)
        pick = np.where(d_prev <= d_j, prev, j)
        target[has] = norm[pick]
    return label, target


def recording_labels(recording: Recording, t_first: ArrayLike,
                     t_end: ArrayLike) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Label windows with the boxes and resolution of a recording (:func:`window_labels`)."""
    return window_labels(t_first, t_end, recording.box_t, recording.boxes,
                         recording.width, recording.height)


@dataclasses.dataclass(frozen=True, eq=False)
class LabelledWindows:
    """Windows of one or more recordings with their labels, one per scene frame.

    Attributes:
        X: Sparse rows (:class:`~gaze_object_detector.core.sparse.Csr`, float32), windows x
            cells.
        label: int8 per window, 1 if an annotated frame lies in the window.
        box: ``(n, 4)`` normalised ``(cx, cy, w, h)`` targets, NaN where label is 0.
        t_first: Time (ns) of each window's oldest sample.
        t_end: The scene frame's time (ns), the window's end.
        t_last: Time (ns) of each window's newest sample (<= t_end).
        recording: Recording id per window (str).
        subject: Subject per window (str).
        frame_label: int8 per window, 1 if the window's own scene frame (``t_end``) is
            annotated: the truth of "is the wearer looking at an object now".
        scenario: Scenario per window (``recording.json`` ``scenario``; ``walk`` if absent).
    """

    X: Csr
    label: NDArray[np.int8]
    box: NDArray[np.float64]
    t_first: NDArray[np.int64]
    t_end: NDArray[np.int64]
    t_last: NDArray[np.int64]
    recording: NDArray[np.str_]
    subject: NDArray[np.str_]
    frame_label: NDArray[np.int8]
    scenario: NDArray[np.str_]

    def __len__(self) -> int:
        """Return the number of windows."""
        return int(self.X.shape[0])

    def target(self, kind: str = 'window') -> NDArray[np.int8]:
        """Return the classifier's training target for ``kind``.

        ``label`` for ``'window'`` (the paper's), ``frame_label`` for ``'frame'`` (what the
        node answers: an object at the newest frame).

        Raises:
            ValueError: ``kind`` is not one of :data:`TARGET_LABELS`.
        """
        if kind not in TARGET_LABELS:
            raise ValueError(f'unknown classifier label {kind!r}; use one of {TARGET_LABELS}')
        return self.label if kind == 'window' else self.frame_label

    def take(self, rows: RowSelection) -> LabelledWindows:
        """Return the windows at ``rows`` (index array, boolean mask or slice)."""
        if isinstance(rows, slice):
            rows = np.arange(len(self))[rows]
        return LabelledWindows(self.X.take(rows), **{
            name: getattr(self, name)[rows] for name in _COLUMNS})

    @staticmethod
    def concat(parts: list[LabelledWindows], n_cols: int) -> LabelledWindows:
        """Windows of several parts, in order (``n_cols``: cells, for an empty list)."""
        return LabelledWindows(
            Csr.vstack([p.X for p in parts], n_cols),
            **{name: np.concatenate([getattr(p, name) for p in parts])
               if parts else _empty_column(name) for name in _COLUMNS})

    def save(self, path: Path | str) -> None:
        """Write to an ``.npz`` file (atomically; no pickle)."""
        arrays = {'indptr': self.X.indptr, 'indices': self.X.indices, 'data': self.X.data,
                  'shape': np.asarray(self.X.shape, np.int64)}
        arrays.update({name: getattr(self, name) for name in _COLUMNS})
        for name in _TEXT_COLUMNS:
            arrays[name] = arrays[name].astype(str)
        with atomic_file(Path(path), 'wb') as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]

    @classmethod
    def load(cls, path: Path | str) -> LabelledWindows:
        """Read a file written by :meth:`save`.

        Raises:
            OSError: the file cannot be read.
            ValueError: it is not such a file: truncated, empty, bit-flipped (a zip, zlib or
                CRC error), a missing array, or arrays whose shapes do not fit together.
        """
        import zipfile
        import zlib

        try:
            with np.load(path, allow_pickle=False) as z:
                X = Csr.from_arrays(z['indptr'], z['indices'], z['data'], z['shape'])
                columns = {name: z[name] for name in _COLUMNS}
        except (zipfile.BadZipFile, EOFError, zlib.error, KeyError, IndexError,
                TypeError) as err:
            raise ValueError(f'{path}: not a windows file ({type(err).__name__}: '
                             f'{str(err)[:80]})') from err
        if any(len(v) != X.shape[0] for v in columns.values()):
            raise ValueError(f'{path}: window columns differ in length')
        return cls(X, **columns)


_COLUMNS = ('label', 'box', 't_first', 't_end', 't_last', 'recording', 'subject',
            'frame_label', 'scenario')
_TEXT_COLUMNS = ('recording', 'subject', 'scenario')


def _empty_column(name: str) -> NDArray[Any]:   # the column's dtype
    if name == 'box':
        return np.zeros((0, 4))
    if name in _TEXT_COLUMNS:
        return np.zeros(0, str)
    return np.zeros(0, np.int8 if name in ('label', 'frame_label') else np.int64)


#: ``--protocol-phases`` choices: ``drop`` windows overlapping a protocol phase, or ``keep``.
PROTOCOL_PHASES = ('drop', 'keep')
#: What a classifier learns (``LabelledWindows.target``): ``window``, the paper's label (an
#: annotated frame anywhere in the window), or ``frame``, the box flag of the window's own
#: (newest) scene frame, the question a deployed detector answers.
TARGET_LABELS = ('window', 'frame')

#: Scenario of a recording whose ``recording.json`` names none.
DEFAULT_SCENARIO = 'walk'


def scenario_of(rec: Recording) -> str:
    """Return a recording's scenario (``meta['scenario']``, ``walk`` when absent)."""
    value = getattr(rec, 'meta', {}).get('scenario', DEFAULT_SCENARIO)
    if not isinstance(value, str) or not value:
        raise FeatureConfigError(f'recording {rec.recording_id!r}: recording.json '
                                 f'"scenario" must be a non-empty string, got {value!r}')
    return value


def protocol_intervals(rec: Recording) -> list[tuple[int, int]]:
    """Return the ``[start, end]`` (ns) of every protocol phase in ``recording.json`` ``protocol``.

    ``protocol`` maps a phase name (``calibration``, ``validation``) to ``[start_ns,
    end_ns]`` (``data.simulate`` writes it); a recording without it has none.

    Raises:
        FeatureConfigError: ``protocol`` is not such a mapping.
    """
    spec = getattr(rec, 'meta', {}).get('protocol', {})
    bad = FeatureConfigError(
        f'recording {rec.recording_id!r}: recording.json "protocol" must map phase names to '
        f'[start_ns, end_ns] integer pairs with start <= end, got {spec!r:.200}')
    if not isinstance(spec, dict):
        raise bad
    out = []
    for value in spec.values():
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                or value[0] > value[1]):
            raise bad
        out.append((int(value[0]), int(value[1])))
    return out


def outside_intervals(t_first: NDArray[np.int64], t_end: NDArray[np.int64],
                      intervals: Sequence[tuple[int, int]]) -> NDArray[np.bool_]:
    """Return True for each window ``[t_first, t_end]`` overlapping none of ``intervals``."""
    keep = np.ones(len(t_end), dtype=bool)
    for lo, hi in intervals:
        keep &= ~((np.asarray(t_first) <= hi) & (np.asarray(t_end) >= lo))
    return keep


def deployment_windows(win: LabelledWindows,
                       intervals: Sequence[tuple[int, int]]) -> LabelledWindows:
    """Return the windows a deployment sees: those overlapping no ``intervals``."""
    return win.take(outside_intervals(win.t_first, win.t_end, intervals))


def recording_windows(rec: Recording, config: FeatureConfig,
                      protocol_phases: str = 'keep') -> LabelledWindows:
    """Return the labelled windows of one recording.

    Args:
        rec: The recording.
        config: Feature configuration (its resolution must be the recording's).
        protocol_phases: ``keep`` every window, or ``drop`` those overlapping a protocol
            phase (:func:`protocol_intervals`; calibration and validation are not what a
            deployed detector sees).

    Raises:
        FeatureConfigError: the recording's resolution differs from the config's, or its
            ``protocol`` / ``scenario`` fields are malformed.
    """
    if protocol_phases not in PROTOCOL_PHASES:
        raise FeatureConfigError(f'protocol phases {protocol_phases!r}: use one of '
                                 f'{PROTOCOL_PHASES}')
    if (rec.width, rec.height) != (config.width, config.height):
        raise FeatureConfigError(
            f'recording {rec.recording_id!r} is {rec.width}x{rec.height} but the feature '
            f'config expects {config.width}x{config.height}')
    scenario = scenario_of(rec)
    intervals = protocol_intervals(rec) if protocol_phases == 'drop' else []
    X, t_first, t_end, t_last = featurize_arrays(rec.gaze_t, rec.gaze_xyz, rec.frame_t, config)
    label, box = recording_labels(rec, t_first, t_end)
    frame_label = np.isin(t_end, np.asarray(rec.box_t, dtype=np.int64)).astype(np.int8)
    n = len(t_end)
    win = LabelledWindows(X, label, box.reshape(-1, 4), t_first, t_end, t_last,
                          np.full(n, str(rec.recording_id)), np.full(n, str(rec.subject)),
                          frame_label, np.full(n, scenario))
    return deployment_windows(win, intervals) if intervals else win


def labelled_windows(recordings: Sequence[Recording], config: FeatureConfig,
                     protocol_phases: str = 'keep') -> LabelledWindows:
    """Compute the offline windows of recordings with their labels, in order.

    ``protocol_phases``: as :func:`recording_windows`.

    Raises:
        FeatureConfigError: a recording's resolution differs from the config's.
    """
    recs: Sequence[Recording] = (recordings if isinstance(recordings, (list, tuple))
                                 else [recordings])  # type: ignore[list-item]
    return LabelledWindows.concat([recording_windows(rec, config, protocol_phases)
                                   for rec in recs], config.n_features)
