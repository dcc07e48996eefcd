"""What the demo received and how it scored: :class:`DemoResult`, its JSON and its plot.

Scored per scene frame (each ground-truth frame against the latest evaluation at or before
it): accuracy beside the majority baseline, balanced accuracy, ROC AUC of the published
scores, precision and recall of the published (filtered) flag, and flips per minute of that
flag against the ground truth's (``core.metrics``). Pure numpy (matplotlib only inside
:func:`plot_result`); no rclpy.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, IO

from gaze_object_detector._fs import output_handle
from gaze_object_detector.core.metrics import binary_metrics, pooled_flips_per_minute
import numpy as np


def match_frames(eval_stamp: np.ndarray, frame_t: np.ndarray) -> np.ndarray:
    """Index of the latest evaluation with stamp <= each frame time (-1: none yet)."""
    return np.searchsorted(np.asarray(eval_stamp, np.int64), np.asarray(frame_t, np.int64),
                           side='right') - 1


def _centre_size(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    return np.column_stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2,
                            b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]])


@dataclasses.dataclass
class DemoResult:
    """Everything the demo received and how it scored (arrays are per item, in order)."""

    bags: list[str]
    model: str
    rate: float
    eval_rate_hz: float
    eval_recording: np.ndarray  # per received evaluation: bag index
    eval_stamp: np.ndarray      # stamp (ns) of the newest gaze sample in the window
    eval_detected: np.ndarray   # an object was detected
    eval_box: np.ndarray        # box corners x1, y1, x2, y2 in pixels (NaN: none)
    eval_latency_s: np.ndarray  # gaze published -> evaluation received (NaN: unknown)
    gt_recording: np.ndarray    # per ground-truth scene frame: bag index
    gt_t: np.ndarray            # frame time (ns)
    gt_detected: np.ndarray
    gt_box: np.ndarray          # x1, y1, x2, y2 of the frame's box (NaN: none)
    gaze_published: int
    gaze_received: int          # the node's own counter
    evaluations_node: int       # the node's own counter
    bag_s: float
    wall_s: float
    simulated: bool = False     # every bag says it holds simulated recordings
    #: Per received evaluation: the published raw score (``object_score``, paired by order
    #: and checked against the stamped hypothesis scores; NaN: not paired).
    eval_score: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    scores_received: int = 0
    score_pairing: str = 'none'  # 'ok', or why the scores could not be paired
    operating: dict[str, str] = dataclasses.field(default_factory=dict)  # the node's
    #: The node's depth fallback at the end (its /diagnostics fields: the bundle in use,
    #: why, windows answered by the 2D fallback); empty in older runs' JSON.
    fallback: dict[str, str] = dataclasses.field(default_factory=dict)
    #: Per ground-truth frame: inside a calibration/validation phase of its recording
    #: (``recording.json`` ``protocol``, stored in the bag); empty: no phases known.
    gt_protocol: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))

    def matched(self) -> np.ndarray:
        """Per ground-truth frame: index into the evaluations (-1: not evaluated)."""
        out = np.full(len(self.gt_t), -1, np.int64)
        for k in range(len(self.bags)):
            ev = np.flatnonzero(self.eval_recording == k)
            fr = np.flatnonzero(self.gt_recording == k)
            pos = match_frames(self.eval_stamp[ev], self.gt_t[fr])
            out[fr[pos >= 0]] = ev[pos[pos >= 0]]
        return out

    def frame_scores(self, idx: np.ndarray) -> np.ndarray | None:
        """Scores of the evaluations ``idx`` (None unless every one was paired)."""
        score = np.asarray(self.eval_score, np.float64)
        if len(score) != len(self.eval_stamp) or not len(idx):
            return None
        out = score[idx]
        return out if np.isfinite(out).all() else None

    def flips(self, idx: np.ndarray, keep: np.ndarray | None = None) -> tuple[float, float]:
        """Flips per minute over the evaluated frames: published flag, ground truth.

        ``keep`` (per ground-truth frame) scores only those frames: each run of consecutive
        kept frames is its own segment, so the time between runs counts neither flips nor
        minutes.
        """
        ok = idx >= 0 if keep is None else (idx >= 0) & np.asarray(keep, bool)
        flag, truth = [], []
        for k in range(len(self.bags)):
            sel = np.flatnonzero(ok & (self.gt_recording == k))
            for run in np.split(sel, np.flatnonzero(np.diff(sel) != 1) + 1):
                flag.append((self.gt_t[run], self.eval_detected[idx[run]]))
                truth.append((self.gt_t[run], self.gt_detected[run]))
        return pooled_flips_per_minute(flag), pooled_flips_per_minute(truth)

    def outside_protocol(self, idx: np.ndarray) -> dict[str, Any] | None:
        """Figures of the evaluated frames outside the protocol phases (None: no phase).

        Every figure of :func:`~gaze_object_detector.core.metrics.binary_metrics`, the flips
        per minute of the published flag and of the truth, and ``frames``.
        """
        if not len(self.gt_protocol) or not np.asarray(self.gt_protocol, bool).any():
            return None
        keep = ~np.asarray(self.gt_protocol, bool)
        ok = (idx >= 0) & keep
        figures = binary_metrics(self.gt_detected[ok], self.eval_detected[idx[ok]],
                                 self.frame_scores(idx[ok]))
        flips, truth = self.flips(idx, keep)
        return {**figures, 'flips_per_min': flips, 'truth_flips_per_min': truth,
                'frames': int(ok.sum())}

    def metrics(self) -> dict[str, Any]:
        """Frames evaluated, honest per-frame figures, flips, box MAE (px), latency, speed."""
        idx = self.matched()
        ok = idx >= 0
        gt = self.gt_detected[ok]
        pred = self.eval_detected[idx[ok]]
        figures = binary_metrics(gt, pred, self.frame_scores(idx[ok]))
        flips, truth_flips = self.flips(idx)
        gt_cs = _centre_size(self.gt_box[ok])
        pred_cs = _centre_size(self.eval_box[idx[ok]])
        both = np.isfinite(gt_cs).all(axis=1) & np.isfinite(pred_cs).all(axis=1)
        err = np.abs(gt_cs[both] - pred_cs[both])
        lat = self.eval_latency_s[np.isfinite(self.eval_latency_s)] * 1e3
        nan = math.nan
        deployment = self.outside_protocol(idx)
        return {
            'frames_total': int(len(self.gt_t)), 'frames_evaluated': int(ok.sum()),
            'frames_with_object': int(gt.sum()),
            **figures,
            'flips_per_min': flips, 'truth_flips_per_min': truth_flips,
            'box_frames': int(both.sum()),
            'box_mae_px': dict(zip(('cx', 'cy', 'w', 'h'),
                                   err.mean(axis=0).tolist() if len(err) else [nan] * 4)),
            'latency_p50_ms': float(np.percentile(lat, 50)) if len(lat) else nan,
            'latency_p99_ms': float(np.percentile(lat, 99)) if len(lat) else nan,
            'evaluations_received': int(len(self.eval_stamp)),
            'evaluations_node': self.evaluations_node,
            'gaze_published': self.gaze_published, 'gaze_received': self.gaze_received,
            'scores_received': self.scores_received, 'score_pairing': self.score_pairing,
            'speed_x_real_time': self.bag_s / self.wall_s if self.wall_s > 0 else nan,
            'outside_protocol': deployment,
            'frames_outside_protocol': None if deployment is None else deployment['frames'],
        }

    def summary(self) -> str:
        """Return the figures as a few lines of text: outside the protocol phases first."""
        m = self.metrics()
        mae = m['box_mae_px']
        scores = '' if self.score_pairing == 'ok' else f' (scores: {self.score_pairing})'
        return '\n'.join([
            f'demo: {len(self.bags)} bag(s) ({", ".join(self.bags)}), model {self.model}, '
            f'replay {self.rate:g}x, node eval_rate_hz {self.eval_rate_hz:g}',
            f'delivered: {m["gaze_received"]} of {m["gaze_published"]} gaze samples reached '
            f'the node; {m["evaluations_received"]} of its {m["evaluations_node"]} '
            'evaluations were received',
            f'scene frames evaluated: {m["frames_evaluated"]} of {m["frames_total"]} '
            f'({m["frames_total"] - m["frames_evaluated"]} before the first full window); '
            f'{m["frames_with_object"]} with an object',
            *self._fallback_lines(),
            *self._deployment_lines(m, scores),
            ('whole run (the calibration/validation phases are labelled "no object" although '
             'the wearer fixates a marker there):' if m['outside_protocol'] else 'whole run:'),
            f'  per scene frame: accuracy {m["accuracy"]:.3f} (majority baseline '
            f'{m["majority"]:.3f})   balanced accuracy {m["balanced_accuracy"]:.3f}   ROC AUC '
            f'{m["roc_auc"]:.3f}{scores}',
            f'  flag flips per minute: published {m["flips_per_min"]:.1f}, ground truth '
            f'{m["truth_flips_per_min"]:.1f}',
            f'at the operating point ({self._operating_text()}): precision '
            f'{m["precision"]:.3f}   recall {m["recall"]:.3f}',
            f'box MAE over {m["box_frames"]} frames with both boxes (px): cx {mae["cx"]:.1f}  '
            f'cy {mae["cy"]:.1f}  w {mae["w"]:.1f}  h {mae["h"]:.1f}',
            f'latency gaze published -> detection received: p50 {m["latency_p50_ms"]:.2f} ms, '
            f'p99 {m["latency_p99_ms"]:.2f} ms',
            f'speed: {self.bag_s:.1f} s of recordings in {self.wall_s:.1f} s = '
            f'{m["speed_x_real_time"]:.1f}x real time',
            *(['data: simulated recordings (not measurements; see bags/README.md)']
              if self.simulated else []),
        ])

    def _fallback_lines(self) -> list[str]:
        answered = self.fallback.get('windows answered by the 2D fallback')
        if answered is None:
            return []
        return [f'depth fallback: the 2D bundle {self.fallback.get("fallback model", "?")} '
                f"answered {answered} of the node's {self.evaluations_node} evaluations; at "
                f'the end the {self.fallback.get("bundle in use", "?")} bundle answered '
                f'({self.fallback.get("bundle in use because", "?")})']

    @staticmethod
    def _deployment_lines(m: dict[str, Any], scores: str) -> list[str]:
        d = m['outside_protocol']
        if d is None:
            return []
        ratio = d['flips_per_min'] / d['truth_flips_per_min'] \
            if d['truth_flips_per_min'] > 0 else math.nan
        return [f'outside the calibration/validation phases (what a deployment sees; '
                f'{d["frames"]} frames):',
                f'  per scene frame: accuracy {d["accuracy"]:.3f} (majority baseline '
                f'{d["majority"]:.3f}; {d["accuracy"] - d["majority"]:+.3f})   balanced '
                f'accuracy {d["balanced_accuracy"]:.3f}   ROC AUC {d["roc_auc"]:.3f}{scores}',
                f'  flag flips per minute: published {d["flips_per_min"]:.1f}, ground truth '
                f'{d["truth_flips_per_min"]:.1f} ({ratio:.2f} x the truth)']

    def _operating_text(self) -> str:
        op = self.operating
        if not op:
            return 'unknown'
        smooth = op.get('flag filter tau_s / hysteresis')   # absent in older runs' JSON
        return (f'threshold: {op.get("threshold", "?")}; flag filter min_on_s / min_off_s: '
                f'{op.get("flag filter min_on_s / min_off_s", "?")} s'
                + ('' if smooth is None else f', tau_s / hysteresis: {smooth}'))


def write_json(result: DemoResult, path: Path | str, out: IO[bytes] | None = None) -> Path:
    """Write the metrics and every received/ground-truth list as JSON (atomically).

    ``out``: write into this open file instead (``_fs.atomic_files``); ``path`` names it.
    """
    path = Path(path)
    data: dict[str, Any] = {'metrics': result.metrics()}
    for field in dataclasses.fields(result):
        value = getattr(result, field.name)
        data[field.name] = value.tolist() if isinstance(value, np.ndarray) else value
    text = json.dumps(data, default=lambda v: None if math.isnan(v) else v).replace('NaN', 'null')
    with output_handle(path if out is None else out) as fh:
        fh.write(text.encode())
    return path


def _shade_phases(axes: Any, offset: np.ndarray, result: DemoResult) -> None:
    """Shade each run of frames inside a protocol phase on every axis (labelled once)."""
    inside = np.asarray(result.gt_protocol, bool)
    if not len(inside) or not inside.any():
        return
    label: str | None = 'calibration / validation (labelled "no object")'
    for k in range(len(result.bags)):
        sel = np.flatnonzero(inside & (result.gt_recording == k))
        for run in np.split(sel, np.flatnonzero(np.diff(sel) != 1) + 1):
            if not len(run):
                continue
            for ax in axes:
                ax.axvspan(offset[run[0]], offset[run[-1]], color='tab:orange', alpha=0.15,
                           lw=0, label=label if ax is axes[0] else None)
            label = None


def _plot_title(result: DemoResult) -> str:
    m = result.metrics()
    d = m['outside_protocol']
    head = f'gaze-object-detector demo on {len(result.bags)} ' \
           f'{"simulated " if result.simulated else ""}bag(s), per scene frame'
    whole = (f'accuracy {m["accuracy"]:.3f} (majority {m["majority"]:.3f}), balanced accuracy '
             f'{m["balanced_accuracy"]:.3f}, ROC AUC {m["roc_auc"]:.3f}, flips/min '
             f'{m["flips_per_min"]:.1f} (truth {m["truth_flips_per_min"]:.1f})')
    if d is None:
        return f'{head}: {whole}'
    return (f'{head}\noutside the shaded phases: accuracy {d["accuracy"]:.3f} (majority '
            f'{d["majority"]:.3f}), balanced accuracy {d["balanced_accuracy"]:.3f}, ROC AUC '
            f'{d["roc_auc"]:.3f}, flips/min {d["flips_per_min"]:.1f} (truth '
            f'{d["truth_flips_per_min"]:.1f})\nwhole run: {whole}')


def plot_result(result: DemoResult, path: Path | str, out: IO[bytes] | None = None) -> Path:
    """Plot the published (filtered) flag, its score and box centres vs ground truth (PNG).

    ``out``: write into this open file instead (``_fs.atomic_files``); ``path`` names it.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    path = Path(path)
    idx = result.matched()
    ok = idx >= 0
    offset = np.zeros(len(result.gt_t))
    start = 0.0
    for k in range(len(result.bags)):
        sel = result.gt_recording == k
        if sel.any():
            t = (result.gt_t[sel] - result.gt_t[sel][0]) / 1e9
            offset[sel] = start + t
            start += t[-1] + 2.0
    gt_cs = _centre_size(result.gt_box)
    pred_cs = np.full_like(gt_cs, math.nan)
    pred_cs[ok] = _centre_size(result.eval_box[idx[ok]])
    pred_det = np.full(len(idx), math.nan)
    pred_det[ok] = result.eval_detected[idx[ok]]
    fig, axes = plt.subplots(3, 1, figsize=(12, 7), sharex=True)
    axes[0].step(offset, result.gt_detected.astype(float) + 0.04, where='post',
                 label='ground truth', color='black')
    axes[0].step(offset, pred_det - 0.04, where='post', color='tab:red',
                 label='node: published flag (after the flag filter)')
    score = result.frame_scores(idx[ok])
    if score is not None:
        frame_score = np.full(len(idx), math.nan)
        frame_score[ok] = score
        axes[0].plot(offset, frame_score, lw=0.6, color='tab:blue', alpha=0.6,
                     label='node: score')
    axes[0].set_yticks([0, 1], ['no object', 'object'])
    for ax, col, name in ((axes[1], 0, 'box centre x (px)'), (axes[2], 1, 'box centre y (px)')):
        ax.plot(offset, gt_cs[:, col], '.', ms=2, color='black', label='ground truth')
        ax.plot(offset, pred_cs[:, col], '.', ms=2, color='tab:red', label='node')
        ax.set_ylabel(name)
    _shade_phases(axes, offset, result)
    axes[0].legend(loc='upper right', fontsize=8, framealpha=0.9)
    axes[-1].set_xlabel('time (s; recordings one after another)')
    fig.suptitle(_plot_title(result), fontsize=10)
    fig.tight_layout()
    try:
        with output_handle(path if out is None else out) as fh:
            fig.savefig(fh, format='png', dpi=100)
    finally:
        plt.close(fig)
    return path
