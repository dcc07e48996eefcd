"""Dataset-level tools: statistics (``inspect``) and feature export (``features``).

Pure NumPy on top of :mod:`recording`, :mod:`heatmap` and :mod:`labels`; no ROS.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
from typing import Any

from gaze_object_detector._fs import atomic_file, check_output
from gaze_object_detector.core.errors import FeatureConfigError, RecordingError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows, LabelledWindows
from gaze_object_detector.data.recording import list_recordings, read_recording, Recording
import numpy as np
from tqdm import tqdm

#: The paper's box statistics (pixels) for comparison in ``inspect``.
PAPER_BOX_STATS = {
    'width': {'min': 16, 'max': 1056, 'mean': 177, 'std': 154},
    'height': {'min': 18, 'max': 955, 'mean': 227, 'std': 185},
}
PAPER_OBJECT_SHARE = 27946 / 102620


def _summary(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {'min': math.nan, 'max': math.nan, 'mean': math.nan, 'std': math.nan}
    return {'min': float(values.min()), 'max': float(values.max()),
            'mean': float(values.mean()), 'std': float(values.std(ddof=1))
            if values.size > 1 else 0.0}


def recording_stats(rec: Recording) -> dict[str, Any]:
    """Statistics of one recording (see :func:`dataset_stats`)."""
    n = len(rec.gaze_t)
    valid = rec.valid
    rate = (n - 1) / rec.duration_s if rec.duration_s > 0 else math.nan
    has_depth = np.isfinite(rec.gaze_xyz[:, 2]) & valid
    frames_with_box = int(rec.frame_has_box().sum())
    return {
        'recording': rec.recording_id, 'subject': rec.subject,
        'scenario': str(rec.meta.get('scenario', '')), 'camera': str(rec.meta.get('camera', '')),
        'width': rec.width, 'height': rec.height,
        'duration_s': rec.duration_s, 'gaze_samples': n, 'gaze_rate_hz': rate,
        'invalid_share': float(1.0 - valid.mean()) if n else math.nan,
        'depth_share': float(has_depth.mean()) if n else math.nan,
        'scene_frames': int(len(rec.frame_t)), 'frames_with_object': frames_with_box,
        'boxes': int(len(rec.box_t)),
        'object_share': frames_with_box / len(rec.frame_t) if len(rec.frame_t) else math.nan,
    }


def _by_scenario(rows: list[dict[str, Any]], widths: list[np.ndarray],
                 heights: list[np.ndarray]) -> dict[str, Any]:
    """Object share and box sizes per scenario (and camera), when a dataset mixes them.

    Keyed ``scenario`` or ``scenario / camera`` when the cameras differ too; empty when all
    recordings share one scenario and one camera.
    """
    keys = [r['scenario'] or '?' for r in rows]
    if len({r['camera'] for r in rows}) > 1:
        keys = [f"{k} / {r['camera'] or '?'}" for k, r in zip(keys, rows)]
    if len(set(keys)) < 2:
        return {}
    out: dict[str, Any] = {}
    for key in sorted(set(keys)):
        idx = [i for i, k in enumerate(keys) if k == key]
        frames = sum(rows[i]['scene_frames'] for i in idx)
        with_obj = sum(rows[i]['frames_with_object'] for i in idx)
        out[key] = {'recordings': len(idx), 'scene_frames': frames,
                    'frames_with_object': with_obj,
                    'object_share': with_obj / frames if frames else math.nan,
                    'box_px': {'width': _summary(np.concatenate([widths[i] for i in idx])),
                               'height': _summary(np.concatenate([heights[i] for i in idx]))}}
    return out


def _format_by_scenario(groups: dict[str, Any]) -> list[str]:
    if not groups:
        return []
    lines = ['', '| scenario | recordings | frames | with object % | box width mean / std | '
             'box height mean / std |', '|---|---:|---:|---:|---:|---:|']
    for key, g in groups.items():
        w, h = g['box_px']['width'], g['box_px']['height']
        lines.append(f"| {key} | {g['recordings']} | {g['scene_frames']} | "
                     f"{100 * g['object_share']:.1f} | {w['mean']:.1f} / {w['std']:.1f} | "
                     f"{h['mean']:.1f} / {h['std']:.1f} |")
    return lines


def dataset_stats(dataset: Path | str, progress: bool = True) -> dict[str, Any]:
    """Statistics of a dataset in the native layout.

    Returns:
        A JSON-serialisable dict: per-recording rows, totals (duration, gaze rate,
        invalid-sample share, share of scene frames with an object) and box width/height
        min/max/mean/std in pixels, beside the paper's figures.
    """
    ids = list_recordings(dataset)
    rows = []
    widths, heights = [], []
    for rid in tqdm(ids, desc='inspect', unit='rec', disable=None if progress else True,
                    leave=False):
        rec = read_recording(Path(dataset) / rid)
        rows.append(recording_stats(rec))
        widths.append(rec.boxes[:, 2] - rec.boxes[:, 0])
        heights.append(rec.boxes[:, 3] - rec.boxes[:, 1])
    samples = sum(r['gaze_samples'] for r in rows)
    frames = sum(r['scene_frames'] for r in rows)
    with_obj = sum(r['frames_with_object'] for r in rows)
    duration = sum(r['duration_s'] for r in rows)
    invalid = sum(r['invalid_share'] * r['gaze_samples'] for r in rows if r['gaze_samples'])
    return {
        'dataset': str(dataset),
        'recordings': rows,
        'total': {
            'recordings': len(rows), 'subjects': len({r['subject'] for r in rows}),
            'duration_s': duration, 'gaze_samples': samples,
            'gaze_rate_hz': samples / duration if duration else math.nan,
            'invalid_share': invalid / samples if samples else math.nan,
            'scene_frames': frames, 'frames_with_object': with_obj,
            'object_share': with_obj / frames if frames else math.nan,
        },
        'box_px': {'width': _summary(np.concatenate(widths)),
                   'height': _summary(np.concatenate(heights))},
        'by_scenario': _by_scenario(rows, widths, heights),
        'paper': {'box_px': PAPER_BOX_STATS, 'object_share': PAPER_OBJECT_SHARE,
                  'scene_frames': 102620, 'frames_with_object': 27946},
    }


def format_stats(stats: dict[str, Any]) -> str:
    """Human-readable tables of :func:`dataset_stats` output."""
    lines = [f"dataset {stats['dataset']}", '',
             '| recording | subject | duration s | gaze Hz | invalid % | frames | '
             'with object % |', '|---|---|---:|---:|---:|---:|---:|']
    for r in stats['recordings']:
        lines.append(f"| {r['recording']} | {r['subject']} | {r['duration_s']:.1f} | "
                     f"{r['gaze_rate_hz']:.1f} | {100 * r['invalid_share']:.1f} | "
                     f"{r['scene_frames']} | {100 * r['object_share']:.1f} |")
    t = stats['total']
    lines += ['', f"total: {t['recordings']} recordings, {t['subjects']} subjects, "
              f"{t['duration_s'] / 60:.1f} min, {t['gaze_samples']} gaze samples at "
              f"{t['gaze_rate_hz']:.1f} Hz, {100 * t['invalid_share']:.1f}% invalid, "
              f"{t['scene_frames']} scene frames, {t['frames_with_object']} with an object "
              f"({100 * t['object_share']:.1f}%; paper "
              f"{100 * stats['paper']['object_share']:.1f}%)", '',
              '| box (px) | min | max | mean | std | paper min | paper max | paper mean | '
              'paper std |', '|---|---:|---:|---:|---:|---:|---:|---:|---:|']
    for axis in ('width', 'height'):
        s, p = stats['box_px'][axis], stats['paper']['box_px'][axis]
        lines.append(f"| {axis} | {s['min']:.0f} | {s['max']:.0f} | {s['mean']:.1f} | "
                     f"{s['std']:.1f} | {p['min']} | {p['max']} | {p['mean']} | {p['std']} |")
    lines += _format_by_scenario(stats.get('by_scenario', {}))
    return '\n'.join(lines)


def _feature_arrays(win: LabelledWindows, config: FeatureConfig, protocol_phases: str,
                    sparse: bool) -> dict[str, Any]:
    import json

    X, label = win.X, win.label
    arrays: dict[str, Any] = {
        'label': label, 'box': win.box.astype(np.float64), 't_first': win.t_first,
        't_end': win.t_end, 'recording': win.recording.astype(str),
        'subject': win.subject.astype(str), 'frame_label': win.frame_label,
        'protocol_phases': np.array(protocol_phases),
        'config': np.array(json.dumps(config.to_dict())),
    }
    if sparse:
        arrays.update(X_data=X.data, X_indices=X.indices, X_indptr=X.indptr,
                      X_shape=np.array(X.shape))
    else:
        dense_bytes = X.shape[0] * X.shape[1] * 4
        if dense_bytes > 4 * 2**30:
            raise FeatureConfigError(f'dense X would take {dense_bytes / 2**30:.1f} GiB '
                                     f'({X.shape[0]} windows x {X.shape[1]} cells); use '
                                     '--sparse')
        arrays['X'] = X.toarray()
    return arrays


def write_features(dataset: Path | str, out: Path | str,
                   make_config: Callable[[int, int], FeatureConfig],
                   sparse: bool = False, progress: bool = True,
                   protocol_phases: str = 'drop', force: bool = False) -> str:
    """Compute labelled windows of every recording and save them as one ``.npz``.

    ``protocol_phases``: ``drop`` windows overlapping a protocol phase, or ``keep`` them
    (``core.labels.recording_windows``). ``out`` may not exist (without ``force``) nor
    equal, contain or lie inside the dataset (``OutputError``).

    Arrays: ``X`` (float32, windows x cells; or CSR parts ``X_data``, ``X_indices``,
    ``X_indptr``, ``X_shape`` with ``sparse``), ``label`` (int8), ``box`` (windows x 4,
    normalised cx, cy, w, h; NaN where label is 0), ``t_first``, ``t_end`` (int64 ns),
    ``recording``, ``subject`` (str), ``frame_label`` (int8, the frame's own box flag),
    ``protocol_phases`` (str), ``config`` (JSON of the feature config). Written to a
    temporary file and renamed, so ``out`` is complete or absent.

    Returns:
        A one-line summary.
    """
    out = check_output(out, [dataset], force)
    ids = list_recordings(dataset)
    parts = []
    config = None
    for rid in tqdm(ids, desc='features', unit='rec', disable=None if progress else True):
        rec = read_recording(Path(dataset) / rid)
        cfg = make_config(rec.width, rec.height)
        if config is not None and cfg != config:
            raise FeatureConfigError(f'{Path(dataset) / rid}: resolution {rec.width}x'
                                     f'{rec.height} differs from earlier recordings '
                                     f'({config.width}x{config.height})')
        config = cfg
        parts.append(labelled_windows([rec], cfg, protocol_phases))
    assert config is not None
    win = LabelledWindows.concat(parts, config.n_features)
    if len(win) == 0:
        hint = ''
        if config.dims == 3:
            hint = ('; 3D features need depth (z) and these recordings have '
                    f"{'none' if not any(len(p) for p in parts) else 'too little'}"
                    ': try --dims 2')
        raise RecordingError(f'{dataset}: no scene frame has a full window '
                             f'({config.describe()}){hint}')
    arrays = _feature_arrays(win, config, protocol_phases, sparse)
    with atomic_file(out, 'wb') as handle:
        np.savez_compressed(handle, **arrays)
    return (f'{win.X.shape[0]} windows x {win.X.shape[1]} cells ({config.describe()}), '
            f'{int(win.label.sum())} with an object -> {out}')
