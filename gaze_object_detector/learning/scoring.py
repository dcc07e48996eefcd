"""A bundle's answers on labelled recordings, and the summary ``predict`` prints of them.

Per window (one per scene frame, as the node evaluates): the score, the raw flag
``score > threshold``, the flag the node publishes (the bundle's flag filter run over each
recording in time order), both labels and whether the window overlaps a protocol phase
(calibration / validation, ``recording.json`` ``protocol``). The summary judges the
published flag against the frame label ("looking at an object now", what the node
answers) and the raw flag against the paper's window label, each beside its majority
baseline, balanced accuracy and ROC AUC. No ROS.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from gaze_object_detector.core.depth_fallback import usable_mask
from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.labels import labelled_windows, outside_intervals, \
    protocol_intervals
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.learning.operating import filter_flags, recording_flips
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle
    from gaze_object_detector.data.recording import Recording


@dataclasses.dataclass
class Predictions:
    """Per-window answers and truth of one or more recordings (equal-length arrays)."""

    recording: NDArray[np.str_]
    t_end: NDArray[np.int64]
    score: NDArray[np.float64]
    detected: NDArray[np.bool_]      # score > threshold (the raw flag)
    flag: NDArray[np.bool_]          # after the bundle's flag filter: what the node publishes
    box: NDArray[np.float64]         # normalised cx, cy, w, h
    label: NDArray[np.int8]          # the paper's window label
    frame_label: NDArray[np.int8]    # the newest scene frame has a box
    true_box: NDArray[np.float64]    # normalised; NaN where the window has none
    protocol: NDArray[np.bool_]      # the window overlaps a protocol phase
    fallback: NDArray[np.bool_]      # answered by the 2D fallback of a 3D bundle

    def __len__(self) -> int:
        """Return the number of windows."""
        return len(self.t_end)

    @classmethod
    def concat(cls, parts: list[Predictions]) -> Predictions:
        """Return the windows of several recordings joined, in order."""
        fields = [f.name for f in dataclasses.fields(cls)]
        return cls(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields})

    def take(self, rows: NDArray[np.bool_] | NDArray[np.intp]) -> Predictions:
        """Return the windows where ``rows`` (a mask) is True, or at ``rows`` (indices)."""
        return Predictions(**{f.name: getattr(self, f.name)[rows]
                              for f in dataclasses.fields(self)})


def predict_recording(rec: Recording, bundle: Bundle, threshold: float | None = None,
                      fallback: Bundle | None = None) -> Predictions:
    """Score every window of ``rec`` (binned at the recording's own size) with ``bundle``.

    ``threshold``: as :meth:`Bundle.predict` (None: the bundle's). The published flag runs
    the bundle's flag filter on ``score`` at that threshold; a bundle without a threshold
    publishes the classifier's own answer (its filter, if any, then has no threshold to
    smooth around and is not run).

    ``fallback`` (a 2D bundle, with a 3D ``bundle``): the node's depth fallback offline.
    Each scene frame is answered by the bundle the node would use at the window's newest
    sample (:func:`~gaze_object_detector.core.depth_fallback.usable_mask`): the 2D one
    while the depth is not usable, else the 3D one; each bundle's flag is its own filter's
    (the node restarts the filter at a switch, so a frame or two after one can differ).
    """
    if fallback is None or bundle.config.dims != 3:
        return _predict_bundle(rec, bundle, threshold)[0]
    p3, last3 = _predict_bundle(rec, bundle, threshold)
    p2, last2 = _predict_bundle(rec, fallback, threshold)
    usable = usable_mask(rec.gaze_xyz)

    def used(t_last: NDArray[np.int64]) -> NDArray[np.bool_]:
        index = np.searchsorted(rec.gaze_t, t_last, side='right') - 1
        return usable[np.clip(index, 0, None)] & (index >= 0)

    rows3 = dict(zip(p3.t_end[used(last3)].tolist(), np.flatnonzero(used(last3)).tolist()))
    on_2d = ~used(last2)
    parts = [p2.take(on_2d)]
    parts[0].fallback[:] = True
    want3 = np.zeros(len(p3), dtype=bool)
    want3[[rows3[t] for t in p2.t_end[~on_2d].tolist() if t in rows3]] = True
    parts.append(p3.take(want3))
    merged = Predictions.concat(parts)
    return merged.take(np.argsort(merged.t_end, kind='stable').astype(np.intp))


def _predict_bundle(rec: Recording, bundle: Bundle, threshold: float | None
                    ) -> tuple[Predictions, NDArray[np.int64]]:
    """Return ``bundle``'s predictions of ``rec`` and each window's newest sample time."""
    config = dataclasses.replace(bundle.config, width=rec.width, height=rec.height)
    win = labelled_windows([rec], config)
    if not len(win):
        none = np.zeros(0, bool)
        return Predictions(win.recording, win.t_end, np.zeros(0), none, none,
                           np.zeros((0, 4)), win.label, win.frame_label, np.zeros((0, 4)),
                           none, none), win.t_last
    score, detected, norm = bundle.predict(win.X, threshold=threshold)
    cut = bundle.threshold if threshold is None else threshold
    if cut is None:
        flag = np.asarray(detected, bool)
    else:
        flag = filter_flags(win.recording, win.t_end, np.asarray(score, np.float64), cut,
                            FlagFilter(**bundle.flag_filter))
    intervals = protocol_intervals(rec)
    protocol = (~outside_intervals(win.t_first, win.t_end, intervals) if intervals
                else np.zeros(len(win), bool))
    return Predictions(win.recording, win.t_end, np.asarray(score, np.float64),
                       np.asarray(detected, bool), flag, np.asarray(norm, np.float64),
                       win.label, win.frame_label, np.asarray(win.box, np.float64),
                       protocol, np.zeros(len(win), bool)), win.t_last


def _fmt(value: float) -> str:
    return 'n/a' if math.isnan(value) else f'{value:.3f}'


def _flips(p: Predictions, values: NDArray[np.bool_]) -> str:
    rate = recording_flips(p.recording, p.t_end, values)
    return 'n/a' if math.isnan(rate) else f'{rate:.1f}'


def _block(p: Predictions) -> list[str]:
    frame = binary_metrics(p.frame_label, p.flag, p.score)
    raw = binary_metrics(p.frame_label, p.detected, p.score)
    window = binary_metrics(p.label, p.detected, p.score)
    one_class = ' (one class only: AUC undefined)' if len(set(p.frame_label.tolist())) < 2 \
        else ''
    return [
        f'  per scene frame ({int(p.frame_label.sum())} of {len(p)} with an object): '
        f'ROC AUC {_fmt(frame["roc_auc"])}{one_class}',
        f'    published flag: accuracy {_fmt(frame["accuracy"])} (majority baseline '
        f'{_fmt(frame["majority"])})   balanced accuracy {_fmt(frame["balanced_accuracy"])}'
        f'   precision {_fmt(frame["precision"])}   recall {_fmt(frame["recall"])}',
        f'    raw flag (score > threshold): accuracy {_fmt(raw["accuracy"])}   balanced '
        f'accuracy {_fmt(raw["balanced_accuracy"])}',
        f'    flips per minute: published {_flips(p, p.flag)}, raw {_flips(p, p.detected)}, '
        f'truth {_flips(p, p.frame_label.astype(bool))}',
        f"  per window, the paper's label ({int(p.label.sum())} with an object): ROC AUC "
        f'{_fmt(window["roc_auc"])}   raw flag: accuracy {_fmt(window["accuracy"])} '
        f'(majority baseline {_fmt(window["majority"])})   balanced accuracy '
        f'{_fmt(window["balanced_accuracy"])}',
    ]


def summary_lines(p: Predictions) -> list[str]:
    """Return the figures ``predict`` prints: outside the protocol phases first, then all."""
    lines: list[str] = []
    n_rec = len(set(p.recording.tolist()))
    if len(p) and not p.label.any() and not p.frame_label.any():
        return [f'no annotated box in these {n_rec} recording(s), so nothing to score '
                f'against: of {len(p)} scene frames the published flag reads "object" in '
                f'{p.flag.mean():.1%} (raw flag {p.detected.mean():.1%}); median score '
                f'{np.median(p.score):.3f}']
    if p.protocol.any():
        outside = p.take(~p.protocol)
        lines.append(f'outside the calibration/validation phases (what a deployment sees; '
                     f'{len(outside)} of {len(p)} windows):')
        lines += _block(outside) if len(outside) else ['  no window']
        lines.append('all windows (the protocol phases are labelled "no object" although '
                     'the wearer fixates a marker there):')
    else:
        lines.append(f'all {len(p)} windows of {n_rec} recording(s):')
    return lines + _block(p)
