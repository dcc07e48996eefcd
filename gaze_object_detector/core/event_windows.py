"""The event features of many windows at once (offline): the same values as online.

:func:`label_stream` runs the causal per-sample stage (:class:`.events.SampleLabeller`)
over a stream; :func:`window_event_features` then gives every window's features from
prefix sums over samples and runs and slice extremes, exactly what
:class:`.events.SlidingEvents` keeps incrementally (``test/test_events.py`` proves it).
``heatmap.featurize_arrays`` appends them to the heatmap cells. Pure NumPy.
"""

from __future__ import annotations

from gaze_object_detector.core.event_depth import robust_depth_windows
from gaze_object_detector.core.events import (depth_mm, event_names, EventConfig,
                                              finish_window, run_contrib, SampleLabeller)
import numpy as np

_NAMES = ('a', 'b', 'v', 'step_q', 'label', 'new_run', 'fix_q', 'amp_q', 'fix_age',
          'slow_age', 'idt_age')


def label_stream(t: np.ndarray, xy: np.ndarray, config: EventConfig) -> dict[str, np.ndarray]:
    """Run :class:`SampleLabeller` over a stream of valid samples (offline).

    Returns:
        Per sample ``a``, ``b`` (deg), ``v`` (deg/s), ``step_q``, ``label``, ``new_run``,
        ``fix_q``, ``amp_q``, the three ages (ns), and ``idt_close`` (the sample closing
        each I-DT fixation) with ``idt_onset``/``idt_offset`` (ns).
    """
    lab = SampleLabeller(config)
    rows, closed = [], []
    for ti, (x, y) in zip(np.asarray(t, np.int64).tolist(), np.asarray(xy)[:, :2].tolist()):
        rows.append(lab.step(ti, x, y))
        if lab.closed is not None:
            closed.append(lab.closed)
    names = _NAMES
    cols = list(zip(*rows)) if rows else [()] * len(names)
    out = {n: np.array(c, dtype=np.float64 if n in 'abv' else np.int64)
           for n, c in zip(names, cols)}
    fix = np.array(closed, np.int64).reshape(-1, 3)
    out.update(idt_onset=fix[:, 0], idt_offset=fix[:, 1], idt_close=fix[:, 2])
    return out


def _prefix(values: np.ndarray) -> np.ndarray:
    out = np.zeros(len(values) + 1, np.int64)
    np.cumsum(values, out=out[1:])
    return out


def window_event_features(t: np.ndarray, xyz: np.ndarray, inv_after: np.ndarray,
                          start: np.ndarray, end: np.ndarray, config: EventConfig,
                          dims: int) -> np.ndarray:
    """Event features of the windows ``[start, end)`` of a stream of valid samples.

    Args:
        t: Valid sample times (ns), in stream order.
        xyz: Their x, y (px) and, in 3D, z (m).
        inv_after: For each invalid sample of the stream, the index (into ``t``) of the
            valid sample before it (-1: none), non-decreasing.
        start: First valid sample of each window; ``end``: one past its newest.
        config: The events config.
        dims: 2 or 3 (3: with the depth features; ``config.depth_stats`` names which).

    Returns:
        ``(n_windows, len(event_names(dims)))`` float64.
    """
    n_feat = len(event_names(dims, config.depth_stats))
    if len(start) == 0:
        return np.zeros((0, n_feat))
    s = label_stream(t, xyz, config)
    label = s['label']
    contrib = np.array([run_contrib(int(lb), int(f), int(q)) for lb, f, q in
                        zip(label.tolist(), s['fix_q'].tolist(), s['amp_q'].tolist())],
                       np.int64).reshape(-1, 4)
    run = np.cumsum(s['new_run']) - 1
    run_last = np.flatnonzero(np.r_[run[1:] != run[:-1], True])
    run_prefix = np.vstack([np.zeros((1, 4), np.int64), np.cumsum(contrib[run_last], axis=0)])
    steps = _prefix(s['step_q'])
    counts = [_prefix(label == c) for c in (0, 1, 2)]
    zq = (np.array([depth_mm(z) for z in np.asarray(xyz)[:, 2].tolist()], np.int64)
          if dims == 3 else np.zeros(len(t), np.int64))
    z1, z2 = _prefix(zq), _prefix(zq * zq)
    inv_after = np.asarray(inv_after, np.int64)
    ages = np.stack([s['fix_age'], s['slow_age'], s['idt_age']], axis=1).tolist()
    start, end = np.asarray(start, np.int64), np.asarray(end, np.int64)
    last = end - 1
    tot = (run_prefix[run[last]] - run_prefix[run[start]] + contrib[last]).tolist()
    n_inv = (np.searchsorted(inv_after, last, 'left')
             - np.searchsorted(inv_after, start, 'left')).tolist()
    idt_n = (np.searchsorted(s['idt_close'], last, 'right')
             - np.searchsorted(s['idt_close'], start, 'left')).tolist()
    ext = _extremes([s['v'], s['a'], s['b'], zq], start, end)
    disp = ((ext[1][0] - ext[1][1]) + (ext[2][0] - ext[2][1])).tolist()
    v_peak = ext[0][0].tolist()
    lab = np.stack([c[end] - c[start] for c in counts], axis=1).tolist()
    span, path = (t[last] - t[start]).tolist(), (steps[end] - steps[start + 1]).tolist()
    depth = (np.stack([zq[last], z1[end] - z1[start], z2[end] - z2[start], ext[3][0],
                       ext[3][1]], axis=1).tolist() if dims == 3 else None)
    out = np.empty((len(start), n_feat))
    n_raw = len(event_names(dims))
    if n_feat > n_raw:
        out[:, n_raw:] = robust_depth_windows(t, zq, start, end)
    for w, n in enumerate((end - start).tolist()):
        k = tot[w]
        out[w, :n_raw] = finish_window(n, n_inv[w], span[w], tuple(ages[last[w]]), k[0], k[1],
                                       k[2], k[3], v_peak[w], path[w], disp[w],
                                       tuple(lab[w]), idt_n[w],
                                       None if depth is None else tuple(depth[w]))
    return out


def _extremes(columns: list[np.ndarray], start: np.ndarray,
              end: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per window ``[start, end)``: (max, min) of each column (exact: no arithmetic)."""
    lengths = end - start
    out = []
    for col in columns:
        if len(lengths) and (lengths == lengths[0]).all():   # equal windows: one view
            view = np.lib.stride_tricks.sliding_window_view(col, int(lengths[0]))[start]
            out.append((view.max(axis=1), view.min(axis=1)))
        else:
            out.append((np.array([col[a:e].max() for a, e in zip(start, end)]),
                        np.array([col[a:e].min() for a, e in zip(start, end)])))
    return out


def stream_events(gaze_t: np.ndarray, gaze_xyz: np.ndarray, valid: np.ndarray,
                  start: np.ndarray, end: np.ndarray, config: EventConfig,
                  dims: int) -> np.ndarray:
    """:func:`window_event_features` of a whole stream given its validity mask."""
    valid = np.asarray(valid, bool)
    inv_after = (np.cumsum(valid) - 1)[~valid]
    return window_event_features(np.asarray(gaze_t, np.int64)[valid],
                                 np.asarray(gaze_xyz, np.float64)[valid], inv_after, start,
                                 end, config, dims)
