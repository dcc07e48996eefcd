"""The event features of many windows at once (offline): the same values as online.

:func:`label_stream` runs the causal per-sample stage (:class:`.events.SampleLabeller`)
over a stream; :func:`window_event_features` then gives every window's features from
prefix sums over samples and runs and slice extremes, exactly what
:class:`.events.SlidingEvents` keeps incrementally (``test/test_events.py`` proves it).
``heatmap.featurize_arrays`` appends them to the heatmap cells. Pure NumPy.
"""

from __future__ import annotations

from gaze_object_detector.core.events import (_contrib, _finish, depth_mm, event_names,
                                              EventConfig, SampleLabeller)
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
        dims: 2 or 3 (3: with the depth features).

    Returns:
        ``(n_windows, len(event_names(dims)))`` float64.
    """
    n_feat = len(event_names(dims))
    if len(start) == 0:
        return np.zeros((0, n_feat))
    s = label_stream(t, xyz, config)
    label = s['label']
    contrib = np.array([_contrib(int(lb), int(f), int(q)) for lb, f, q in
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
    out = np.empty((len(start), n_feat))
    for w, (a, e) in enumerate(zip(np.asarray(start).tolist(), np.asarray(end).tolist())):
        last = e - 1
        tot = (run_prefix[run[last]] - run_prefix[run[a]] + contrib[last]).tolist()
        sl = slice(a, e)
        n_inv = int(np.searchsorted(inv_after, last, 'left')
                    - np.searchsorted(inv_after, a, 'left'))
        disp = ((float(s['a'][sl].max()) - float(s['a'][sl].min()))
                + (float(s['b'][sl].max()) - float(s['b'][sl].min())))
        idt_n = int(np.searchsorted(s['idt_close'], last, 'right')
                    - np.searchsorted(s['idt_close'], a, 'left'))
        depth = ((int(zq[last]), int(z1[e] - z1[a]), int(z2[e] - z2[a]), int(zq[sl].max()),
                  int(zq[sl].min())) if dims == 3 else None)
        out[w] = _finish(e - a, n_inv, int(t[last] - t[a]), tuple(ages[last]), tot[0], tot[1],
                         tot[2], tot[3], float(s['v'][sl].max()),
                         int(steps[e] - steps[a + 1]), disp,
                         tuple(int(c[e] - c[a]) for c in counts), idt_n, depth)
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
