"""Eye-movement events of a gaze stream, online and offline: I-VT, I-DT and window features.

Gaze pixels become angles with the scene camera's intrinsics (:class:`EventConfig`: focal
lengths and principal point, an equidistant (f-theta) lens, which is what the wide scene
lenses roughly are; lens distortion is not applied): ``a = (x - cx) / fx`` and
``b = (y - cy) / fy`` in degrees. Per valid sample (the samples the heatmap keeps):

- positions smoothed by a causal mean over ``smooth_samples`` valid samples, and the
  angular velocity between smoothed positions as many samples apart (none within the
  first samples after a step of more than ``max_gap_s``);
- I-VT with hysteresis: a saccade starts above ``saccade_on_deg_s`` and ends below
  ``saccade_off_deg_s``; outside saccades a sample is a fixation below ``fixation_deg_s``,
  else smooth pursuit. A fixation is a run of fixation samples lasting at least
  ``fixation_min_s`` (as pymovements' ``ivt``; ``saccade_off_deg_s >= fixation_deg_s``
  makes its fixations exactly those of ``ivt`` at ``fixation_deg_s``);
- I-DT (Salvucci and Goldberg, as pymovements' ``idt``, on the smoothed positions): a window
  of ``idt_min_samples`` whose dispersion ``(max a - min a) + (max b - min b)`` is within
  ``idt_dispersion_deg`` grows until a sample breaks it (that sample closes the fixation).

:class:`SlidingEvents` keeps the per-window features (:func:`event_names`) of the sliding
window in O(1) per sample (amortised: running integer sums, monotonic deques for the
extremes); :func:`window_event_features` computes them offline for many windows, the same
values. Sums are of integers (ns, micro-degrees, mm) so online and offline agree exactly.
Pure NumPy and the standard library.
"""

from __future__ import annotations

from collections import deque
import dataclasses
import math
from typing import Any

from gaze_object_detector.core.errors import FeatureConfigError
from gaze_object_detector.core.event_depth import ROBUST_NAMES, RobustDepth
import numpy as np

_DEG = 180.0 / math.pi
_NS = 1_000_000_000

#: Scene camera intrinsics ``(fx, fy, cx, cy)`` in pixels by resolution. Pupil Invisible:
#: a real export's ``scene_camera.json`` (test/data/pupil_invisible_example). Neon: no
#: measured intrinsics at hand: an equidistant lens covering the documented 103 deg over
#: 1600 px, centred. Pupil Core world camera at 1280 x 720: Pupil Capture's default
#: intrinsics ("Pupil Cam1 ID2", ``camera_models.py``). docs/simulator.md ("Cameras").
CAMERA_INTRINSICS: dict[tuple[int, int], tuple[float, float, float, float]] = {
    (1088, 1080): (758.4496713313719, 757.7808640950572, 527.8879057509266, 533.5321970486801),
    (1600, 1200): (890.0, 890.0, 800.0, 600.0),
    (1280, 720): (829.4, 799.6, 659.9, 373.1),
}

_BASE_NAMES = ('fix_age', 'slow_age', 'idt_age', 'fix_count', 'fix_dur_mean', 'sacc_count',
               'sacc_amp_mean', 'v_peak', 'v_mean', 'dispersion', 'path', 'fix_share',
               'pursuit_share', 'sacc_share', 'invalid_share', 'idt_count')
_DEPTH_NAMES = ('z_last', 'z_mean', 'z_sd', 'z_range')
#: ``EventConfig.depth_stats``: the depth columns in 3D. ``raw``: mean, sd, range and the
#: newest sample (the first bundles'); ``robust``: those, then :data:`.event_depth.ROBUST_NAMES`.
DEPTH_STATS = {'raw': _DEPTH_NAMES, 'robust': _DEPTH_NAMES + ROBUST_NAMES}


def event_names(dims: int, depth_stats: str = 'raw') -> list[str]:
    """Names of the window event features (units: s, counts, deg, deg/s, shares, m, 1/s)."""
    return list(_BASE_NAMES) + (list(DEPTH_STATS[depth_stats]) if dims == 3 else [])


_COUNTS = {'idt_min_samples': 2, 'window': 0, 'smooth_samples': 1}   # integers, least values


@dataclasses.dataclass(frozen=True)
class EventConfig:
    """Camera geometry and the named thresholds of the event detectors.

    Attributes:
        fx, fy: Focal lengths (px per radian); cx, cy: principal point (px).
        fixation_deg_s: I-VT: below this velocity (outside a saccade) a fixation sample.
        saccade_on_deg_s: I-VT hysteresis: a saccade starts above this velocity.
        saccade_off_deg_s: ... and ends below this one (>= ``fixation_deg_s``).
        fixation_min_s: Shortest I-VT fixation (first to last sample).
        max_gap_s: No velocity across a longer step between valid samples.
        idt_dispersion_deg: I-DT dispersion threshold (deg).
        idt_min_samples: I-DT minimum window (samples; 20 = 100 ms at 200 Hz).
        window: The event features' window in valid samples (the newest ``window``);
            0: the heatmap's window (count or time).
        smooth_samples: Positions are the mean of the last this many samples (20 ms at
            200 Hz: a tracker's sample noise of 0.3 deg would otherwise read as 85 deg/s);
            velocity is over as many samples. 1: raw positions, the previous sample.
        depth_stats: The depth columns in 3D (:data:`DEPTH_STATS`): ``raw`` (a config
            without the key, as the first bundles store it) or ``robust``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    fixation_deg_s: float = 30.0
    saccade_on_deg_s: float = 100.0
    saccade_off_deg_s: float = 60.0
    fixation_min_s: float = 0.06
    max_gap_s: float = 0.05
    idt_dispersion_deg: float = 1.5
    idt_min_samples: int = 20
    window: int = 0
    smooth_samples: int = 4
    depth_stats: str = 'raw'

    def __post_init__(self) -> None:
        """Validate; raise :class:`FeatureConfigError` naming the bad field."""
        if self.depth_stats not in DEPTH_STATS:
            raise FeatureConfigError(f'events config: depth_stats={self.depth_stats!r} is '
                                     f'invalid; use one of {sorted(DEPTH_STATS)}')
        for f in dataclasses.fields(self):
            if f.name == 'depth_stats':
                continue
            value = getattr(self, f.name)
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and math.isfinite(value))
            if f.name in _COUNTS:
                ok = ok and isinstance(value, int) and value >= _COUNTS[f.name]
            elif f.name not in ('cx', 'cy'):
                ok = ok and value > 0
            if not ok:
                raise FeatureConfigError(f'events config: {f.name}={value!r} is invalid; use a '
                                         f'finite number (> 0; integers: {_COUNTS} at least)')
            if f.name not in _COUNTS:
                object.__setattr__(self, f.name, float(value))
        if not self.fixation_deg_s <= self.saccade_off_deg_s <= self.saccade_on_deg_s:
            raise FeatureConfigError('events config: need fixation_deg_s <= saccade_off_deg_s '
                                     f'<= saccade_on_deg_s, got {self.fixation_deg_s:g}, '
                                     f'{self.saccade_off_deg_s:g}, {self.saccade_on_deg_s:g}')

    @classmethod
    def for_camera(cls, width: int, height: int) -> EventConfig:
        """Return the default config of a known camera resolution (:data:`CAMERA_INTRINSICS`)."""
        try:
            fx, fy, cx, cy = CAMERA_INTRINSICS[(int(width), int(height))]
        except KeyError:
            raise FeatureConfigError(f'no scene camera intrinsics for {width}x{height}; known: '
                                     f'{sorted(CAMERA_INTRINSICS)} (give fx, fy, cx, cy in '
                                     'the events config)') from None
        return cls(fx, fy, cx, cy)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EventConfig:
        """Build from :func:`dataclasses.asdict` output; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(data, dict):
            raise FeatureConfigError(f'events config: {data!r:.200} is not a mapping')
        unknown = sorted(set(data) - names)
        missing = sorted({'fx', 'fy', 'cx', 'cy'} - set(data))
        if unknown or missing:
            raise FeatureConfigError(f'events config: unknown field(s) {unknown}, missing '
                                     f'{missing}; allowed: {sorted(names)}')
        return cls(**data)


class _MonoDeque:
    """Sliding maximum (``sign`` 1) or minimum (-1) of values pushed with increasing keys."""

    __slots__ = ('q', 'sign')

    def __init__(self, sign: int) -> None:
        self.q: deque[tuple[int, float]] = deque()
        self.sign = sign

    def push(self, key: int, value: float) -> None:
        q, s = self.q, self.sign
        while q and (q[-1][1] <= value if s > 0 else q[-1][1] >= value):
            q.pop()
        q.append((key, value))

    def evict(self, key: int) -> None:
        """Drop entries with a key below ``key``."""
        q = self.q
        while q and q[0][0] < key:
            q.popleft()

    def value(self) -> float:
        return self.q[0][1]


class SampleLabeller:
    """The per-sample stage (causal): angles, velocity, I-VT label, run and I-DT state.

    :meth:`step` takes one valid sample and returns its record (see :data:`RECORD`); the
    same code runs online (:class:`SlidingEvents`) and offline (:func:`label_stream`).
    """

    def __init__(self, config: EventConfig) -> None:
        """Start with no history."""
        c = config
        self.c = c
        self._kx, self._ky = _DEG / c.fx, _DEG / c.fy
        self._gap_ns = int(round(c.max_gap_s * _NS))
        self._fix_min_ns = int(round(c.fixation_min_s * _NS))
        self.reset()

    def reset(self) -> None:
        """Forget the history (a new stream)."""
        self.k = -1
        #: The I-DT fixation the last step closed, ``(onset_ns, offset_ns, k)``, or None.
        self.closed: tuple[int, int, int] | None = None
        self._raw: deque[tuple[int, float, float]] = deque(maxlen=self.c.smooth_samples)
        self._smooth: deque[tuple[float, float, float]] = deque(maxlen=self.c.smooth_samples + 1)
        self._t0 = 0
        self._sacc = False
        self._label = -2
        self._run_t = self._slow_t = 0
        self._run_a = self._run_b = 0.0
        self._slow = False
        self._ws = 0
        self._ws_t: deque[int] = deque()
        self._fix = False
        self._ext = [_MonoDeque(1), _MonoDeque(-1), _MonoDeque(1), _MonoDeque(-1)]

    def angles(self, x: float, y: float) -> tuple[float, float]:
        """Scene pixels to the angular coordinates (deg) of the f-theta model, within +-1e4."""
        return (min(max((x - self.c.cx) * self._kx, -1e4), 1e4),
                min(max((y - self.c.cy) * self._ky, -1e4), 1e4))

    def step(self, t: int, x: float, y: float) -> tuple[Any, ...]:
        """Label one valid sample and return its record.

        Returns:
            ``(a, b, v, step_q, label, new_run, fix_q, amp_q, fix_age_ns, slow_age_ns,
            idt_age_ns)``: label -1 unknown, 0 fixation, 1 pursuit, 2 saccade; step_q the
            micro-degrees to the previous sample (0 if none); fix_q the run's duration (ns)
            once it is a fixation, else -1; amp_q the saccade's amplitude so far (udeg);
            idt_age_ns -1 when no I-DT fixation holds.
        """
        self.k += 1
        self.closed = None
        a, b = self.angles(x, y)
        raw, sm = self._raw, self._smooth
        if raw and not 0 <= t - raw[-1][0] - self._t0 <= self._gap_ns:   # a new segment
            raw.clear()
            sm.clear()
        if not raw:
            self._t0 = t
        raw.append((t - self._t0, a, b))
        n = len(raw)
        ts = sum(r[0] for r in raw) / n
        a, b = sum(r[1] for r in raw) / n, sum(r[2] for r in raw) / n
        prev = sm[-1] if sm else None
        sm.append((ts, a, b))
        v, step_q, label = 0.0, 0, -1
        if prev is not None:
            da, db = a - prev[1], b - prev[2]
            step_q = math.floor(math.sqrt(da * da + db * db) * 1e6)
        old = sm[0]
        if len(sm) == self.c.smooth_samples + 1 and ts > old[0]:
            da, db = a - old[1], b - old[2]
            v = math.sqrt(da * da + db * db) * 1e9 / (ts - old[0])
            if self._sacc:
                self._sacc = not v < self.c.saccade_off_deg_s
            else:
                self._sacc = v > self.c.saccade_on_deg_s
            label = 2 if self._sacc else (0 if v < self.c.fixation_deg_s else 1)
        else:
            self._sacc = False
        new_run = label != self._label
        if new_run:
            self._label, self._run_t = label, t
            self._run_a, self._run_b = (prev[1], prev[2]) if label == 2 and prev else (a, b)
        fix_dur = t - self._run_t
        fix_q = fix_dur if label == 0 and fix_dur >= self._fix_min_ns else -1
        amp_q = 0
        if label == 2:
            da, db = a - self._run_a, b - self._run_b
            amp_q = math.floor(math.sqrt(da * da + db * db) * 1e6)
        slow = label in (0, 1)
        if slow and not self._slow:
            self._slow_t = t
        self._slow = slow
        idt_age = self._idt(t, a, b)
        return (a, b, v, step_q, label, new_run, fix_q, amp_q, fix_dur if label == 0 else 0,
                t - self._slow_t if slow else 0, idt_age)

    def _idt(self, t: int, a: float, b: float) -> int:
        """Advance I-DT by one sample; return the age (ns) of the fixation holding, or -1."""
        k, ext, c = self.k, self._ext, self.c
        for q, value in zip(ext, (a, a, b, b)):
            q.push(k, value)
        self._ws_t.append(t)
        disp = (ext[0].value() - ext[1].value()) + (ext[2].value() - ext[3].value())
        if not self._fix:
            if k - self._ws + 1 < c.idt_min_samples:
                return -1
            if disp > c.idt_dispersion_deg:
                self._ws += 1
                self._ws_t.popleft()
                for q in ext:
                    q.evict(self._ws)
                return -1
            self._fix = True
            if disp < c.idt_dispersion_deg:
                return t - self._ws_t[0]
        elif disp < c.idt_dispersion_deg:
            return t - self._ws_t[0]
        # The sample breaks the dispersion: it closes the fixation (as pymovements' idt).
        self.closed = (self._ws_t[0], t, k)
        self._fix = False
        self._ws = k + 1
        self._ws_t.clear()
        for q in ext:
            q.q.clear()
        return -1


def finish_window(n: int, n_inv: int, span_ns: int, ages: tuple[int, int, int], fix_n: int,
                  fix_ns: int, sacc_n: int, amp_q: int, v_peak: float, path_q: int,
                  disp: float, labels: tuple[int, int, int], idt_n: int,
                  depth: tuple[int, ...] | None) -> list[float]:
    """Return the window's features from its exact aggregates (online and offline)."""
    out = [ages[0] / 1e9, ages[1] / 1e9, max(ages[2], 0) / 1e9, float(fix_n),
           fix_ns / fix_n / 1e9 if fix_n else 0.0, float(sacc_n),
           amp_q / sacc_n / 1e6 if sacc_n else 0.0, v_peak,
           path_q / 1e6 / (span_ns / 1e9) if span_ns > 0 else 0.0, disp, path_q / 1e6,
           labels[0] / n, labels[1] / n, labels[2] / n, n_inv / (n + n_inv),
           float(idt_n + (ages[2] >= 0))]
    if depth is not None:
        z_last, s1, s2, z_hi, z_lo = depth
        mean = s1 / n
        out += [z_last / 1000.0, mean / 1000.0,
                math.sqrt(max(s2 / n - mean * mean, 0.0)) / 1000.0, (z_hi - z_lo) / 1000.0]
    return out


def depth_mm(z: float) -> int:
    """Depth in whole millimetres, clipped to [0, 100] m (the depth features' unit)."""
    return math.floor(min(max(z, 0.0), 100.0) * 1000.0)


def run_contrib(label: int, fix_q: int, amp_q: int) -> tuple[int, int, int, int]:
    """Return a run's share of the window sums: fixation, its ns, saccade, amplitude (udeg)."""
    return (int(fix_q >= 0), max(fix_q, 0), int(label == 2), amp_q if label == 2 else 0)


class SlidingEvents:
    """The event features of the sliding window, O(1) per sample (amortised).

    The window follows the heatmap's rule (the last T valid samples, or the last
    ``window_s`` seconds) or the events config's own ``window``.

    Runs of equal I-VT label count while any of their samples is in the window, with
    their whole duration / amplitude so far; extremes come from monotonic deques.
    """

    def __init__(self, config: EventConfig, window: int, window_s: float | None = None,
                 depth: bool = False) -> None:
        """Create an empty window."""
        self.labeller = SampleLabeller(config)
        self.window = config.window or window
        self._window_ns = (None if window_s is None or config.window
                           else int(round(window_s * _NS)))
        self.depth = depth
        self.n_features = len(event_names(3 if depth else 2, config.depth_stats))
        self.robust = (RobustDepth() if depth and config.depth_stats == 'robust'
                       else None)
        self.reset()

    def reset(self) -> None:
        """Empty the window and forget the history."""
        self.labeller.reset()
        self._samples: deque[tuple[int, int, int, int, int]] = deque()  # k t label step zq
        self._runs: deque[list[int]] = deque()   # label, samples in window, fix_q, amp_q
        self._closed = [0, 0, 0, 0]
        self._steps = self._s1 = self._s2 = 0
        self._labels = [0, 0, 0, 0]   # by label + 1: unknown, fixation, pursuit, saccade
        self._mono = [_MonoDeque(1), _MonoDeque(1), _MonoDeque(-1), _MonoDeque(1),
                      _MonoDeque(-1), _MonoDeque(1), _MonoDeque(-1)]  # v, a, a, b, b, z, z
        self._inv: deque[int] = deque()   # index of the last valid sample before each
        self._idt: deque[int] = deque()   # closing sample of each I-DT fixation
        self._ages = (0, 0, -1)
        if self.robust is not None:
            self.robust.reset()

    def __len__(self) -> int:
        """Return the number of valid samples in the window."""
        return len(self._samples)

    def push_invalid(self) -> None:
        """Count an invalid sample (it enters no window; the invalid share counts it)."""
        if self._samples:
            self._inv.append(self.labeller.k)

    def push(self, t: int, x: float, y: float, z: float = math.nan) -> None:
        """Add one valid sample."""
        (a, b, v, step_q, label, new_run, fix_q, amp_q, *ages) = self.labeller.step(t, x, y)
        k = self.labeller.k
        runs = self._runs
        if new_run or not runs:
            if runs:
                last = runs[-1]
                for i, c in enumerate(run_contrib(last[0], last[2], last[3])):
                    self._closed[i] += c
            runs.append([label, 1, fix_q, amp_q])
        else:
            last = runs[-1]
            last[1] += 1
            last[2], last[3] = fix_q, amp_q
        self._ages = (ages[0], ages[1], ages[2])
        zq = depth_mm(z) if self.depth else 0
        self._samples.append((k, t, label, step_q, zq))
        self._steps += step_q
        self._labels[label + 1] += 1
        self._s1 += zq
        self._s2 += zq * zq
        if self.robust is not None:
            self.robust.push(t, zq)
        for q, value in zip(self._mono, (v, a, a, b, b, zq, zq)):
            q.push(k, value)
        if self.labeller.closed is not None:
            self._idt.append(k)
        samples = self._samples
        if self._window_ns is None:
            while len(samples) > self.window:
                self._evict()
        else:
            horizon = t - self._window_ns
            while samples[0][1] <= horizon:
                self._evict()

    def _evict(self) -> None:
        _k, _t, label, step_q, zq = self._samples.popleft()
        self._steps -= step_q
        self._labels[label + 1] -= 1
        self._s1 -= zq
        self._s2 -= zq * zq
        if self.robust is not None:
            self.robust.pop()
        run = self._runs[0]
        run[1] -= 1
        if run[1] == 0:
            self._runs.popleft()
            for i, c in enumerate(run_contrib(run[0], run[2], run[3])):
                self._closed[i] -= c

    def features(self) -> list[float]:
        """Return the window's event features in :func:`event_names` order; zeros when empty."""
        samples = self._samples
        if not samples:
            return [0.0] * self.n_features
        k0, t_first, _l, step0, _z = samples[0]
        m = []
        for q in self._mono:   # q.evict(k0), then q.value(), inlined (once per window)
            d = q.q
            while d and d[0][0] < k0:
                d.popleft()
            m.append(d[0][1])
        for fifo in (self._inv, self._idt):
            while fifo and fifo[0] < k0:
                fifo.popleft()
        last = self._runs[-1]
        now = run_contrib(last[0], last[2], last[3])
        tot = [c + d for c, d in zip(self._closed, now)]
        lab = self._labels
        depth = ((samples[-1][4], self._s1, self._s2, int(m[5]), int(m[6]))
                 if self.depth else None)
        out = finish_window(len(samples), len(self._inv), samples[-1][1] - t_first,
                            self._ages, tot[0], tot[1], tot[2], tot[3], m[0],
                            self._steps - step0, (m[1] - m[2]) + (m[3] - m[4]),
                            (lab[1], lab[2], lab[3]), len(self._idt), depth)
        if self.robust is not None:
            out += self.robust.features()
        return out


def with_events(idx: np.ndarray, val: np.ndarray, n_cells: int,
                events: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Return a window's sparse row: its cells, then its non-zero event features (float32)."""
    ev = np.array(events, np.float32)
    nz = ev.nonzero()[0]   # np.flatnonzero of a 1-D array, without its Python wrapper
    return np.concatenate((idx, nz + n_cells)), np.concatenate((val, ev[nz]))
