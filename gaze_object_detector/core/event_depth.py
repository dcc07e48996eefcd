"""Robust depth statistics of a window's exact depth samples, online and offline.

The event columns' ``robust`` depth set (``EventConfig.depth_stats``) adds, per window of
valid samples with depth ``z`` (whole millimetres, :func:`.events.depth_mm`; 1 mm at least
so that the log is finite):

- ``z_log_median``: the median of ``ln z`` (z in m);
- ``z_log_iqr``: the interquartile range of ``ln z`` (quartiles by linear interpolation
  between order statistics, NumPy's default ``quantile`` method);
- ``z_band_share``: the share of the window's samples with ``|ln z - median| <=``
  :data:`BAND_LOG` (within -18 % / +22 % of the median depth: 1.3 to 2 sd of the
  calibrated vergence depth error at 0.8 / 0.5 m, 16 / 10 %, docs/simulator.md, so one
  fixation's samples mostly fall inside; narrower than the step from a table top at 0.6 m
  to a wall 1 m or more away);
- ``z_log_slope``: the least-squares slope of ``ln z`` over time (1/s) within the window.

:class:`RobustDepth` keeps a sorted list (``bisect``: O(log T) search, an O(T) memmove at
T = 100) for the order statistics and exact integer running sums (time in microseconds,
``ln z`` in micro-units) for the slope; :func:`robust_depth_windows` gives the same values
for many windows offline. Both end in :func:`finish_robust`, so they agree exactly.
Standard library and NumPy only.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right, insort
from collections import deque
from itertools import accumulate
import math

import numpy as np

#: Names of the robust depth columns, in order.
ROBUST_NAMES = ('z_log_median', 'z_log_iqr', 'z_band_share', 'z_log_slope')
#: Half-width of the band around the median, in ln z.
BAND_LOG = 0.2


def log_micro(zq: int) -> int:
    """Return ``ln z`` of a depth in mm in whole micro-units (the slope's integer unit)."""
    return round(math.log(max(zq, 1)) * 1e6)


def _log_m(zq: int) -> float:
    return math.log(max(zq, 1) / 1000.0)


def _quantile(order: list[int], q: float) -> float:
    """Return NumPy's linear quantile ``q`` of ``ln z`` over the sorted depths (mm)."""
    h = (len(order) - 1) * q
    lo = math.floor(h)
    y = _log_m(order[lo])
    if lo + 1 < len(order):
        y += (h - lo) * (_log_m(order[lo + 1]) - y)
    return y


def finish_robust(order: list[int], sums: tuple[int, int, int, int, int]) -> list[float]:
    """Return the robust columns from the sorted depths (mm) and the slope's sums.

    ``sums``: ``(n, St, Sy, Stt, Sty)`` of time (us, any common origin) and ``ln z``
    (micro-units); the slope is invariant under a shift of either.
    """
    n, st, sy, stt, sty = sums
    if not order:
        return [0.0] * len(ROBUST_NAMES)
    med = _quantile(order, 0.5)
    iqr = _quantile(order, 0.75) - _quantile(order, 0.25)
    lo = math.exp(med - BAND_LOG) * 1000.0
    hi = math.exp(med + BAND_LOG) * 1000.0
    inside = bisect_right(order, hi) - bisect_left(order, lo)
    den = n * stt - st * st
    slope = (n * sty - st * sy) / den if den > 0 else 0.0   # micro-ln / us = 1/s
    return [med, iqr, inside / len(order), slope]


class RobustDepth:
    """The robust depth columns of a sliding window: push the newest, pop the oldest."""

    __slots__ = ('_fifo', '_order', '_n', '_st', '_sy', '_stt', '_sty', '_t0')

    def __init__(self) -> None:
        """Start empty."""
        self.reset()

    def reset(self) -> None:
        """Empty the window."""
        self._fifo: deque[tuple[int, int, int]] = deque()   # zq, t (us), ln z (micro)
        self._order: list[int] = []
        self._n = self._st = self._sy = self._stt = self._sty = 0
        self._t0: int | None = None

    def push(self, t_ns: int, zq: int) -> None:
        """Add a sample at ``t_ns`` with depth ``zq`` (mm)."""
        t = t_ns // 1000
        if self._t0 is None:
            self._t0 = t
        t -= self._t0
        y = log_micro(zq)
        self._fifo.append((zq, t, y))
        insort(self._order, zq)
        self._n += 1
        self._st += t
        self._sy += y
        self._stt += t * t
        self._sty += t * y

    def pop(self) -> None:
        """Drop the oldest sample."""
        zq, t, y = self._fifo.popleft()
        order = self._order
        del order[bisect_left(order, zq)]
        self._n -= 1
        self._st -= t
        self._sy -= y
        self._stt -= t * t
        self._sty -= t * y

    def features(self) -> list[float]:
        """Return the window's robust columns (:data:`ROBUST_NAMES`)."""
        return finish_robust(self._order, (self._n, self._st, self._sy, self._stt, self._sty))


def robust_depth_windows(t: np.ndarray, zq: np.ndarray, start: np.ndarray,
                         end: np.ndarray) -> np.ndarray:
    """Return the robust columns of the windows ``[start, end)`` of a stream (offline).

    Args:
        t: Sample times (ns); zq: their depths (mm, integers).
        start, end: First sample and one past the newest of each window.

    Returns:
        ``(n_windows, 4)`` float64, exactly :class:`RobustDepth`'s values.
    """
    out = np.zeros((len(start), len(ROBUST_NAMES)))
    if len(start) == 0:
        return out
    t_us = (np.asarray(t, np.int64) // 1000).tolist()
    tr = [v - t_us[0] for v in t_us]
    z = np.asarray(zq, np.int64).tolist()
    y = [log_micro(v) for v in z]
    prefix = [list(accumulate(col, initial=0)) for col in
              (tr, y, [v * v for v in tr], [a * b for a, b in zip(tr, y)])]
    zs = np.asarray(zq, np.int64)
    for w, (a, e) in enumerate(zip(np.asarray(start).tolist(), np.asarray(end).tolist())):
        p1, p2, p3, p4 = (p[e] - p[a] for p in prefix)
        out[w] = finish_robust(np.sort(zs[a:e]).tolist(), (e - a, p1, p2, p3, p4))
    return out
