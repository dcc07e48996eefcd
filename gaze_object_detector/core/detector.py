"""The online detector: gaze samples in, one :class:`Detection` per evaluation out.

:class:`OnlineDetector` is the whole decision logic of the ROS node without ROS: it keeps
the sliding window (:class:`~gaze_object_detector.core.heatmap.SlidingHeatmap`), checks
the samples' time (a late sample is dropped; a jump backwards or forwards longer than
``reset_gap_s`` empties the window), schedules evaluations in *sample* time
(``eval_rate_hz``; 0 = every valid sample), waits for ``min_fill`` of the window, runs the
bundle and clamps the box to the image. Fed the samples of a recording, it returns exactly
the offline ``Bundle.predict`` of the offline windows (``test/test_detector.py``).
:meth:`OnlineDetector.push` says what happened to each sample (a :class:`Pushed`: its
:class:`Outcome`, the time jump that reset the window before it, the :class:`Detection`
when evaluated); :class:`DetectorCounts` sums it up for diagnostics.

The operating point is part of the decision: ``threshold`` (None: the bundle's stored one)
and an optional :class:`~gaze_object_detector.core.flag_filter.FlagFilter` on the flag. A
:class:`Detection`'s ``detected`` (and so its box) is the filtered flag; its ``score`` is
the classifier's raw score.

Pure: numpy and the standard library, no clock, no logging.
"""

from __future__ import annotations

import dataclasses
import math
from os import PathLike

from gaze_object_detector.core.bundle import Bundle
from gaze_object_detector.core.detection import (Detection, DetectorCounts, Outcome, PUSHED,
                                                 Pushed)
from gaze_object_detector.core.errors import BundleError, FeatureConfigError, GazeDetectorError
from gaze_object_detector.core.events import SlidingEvents
from gaze_object_detector.core.flag_filter import DEFAULT_THRESHOLD, FlagFilter
from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
import numpy as np
from numpy.typing import NDArray

#: Nanoseconds per second (the one definition; stamps are int ns).
NS_PER_S = 1_000_000_000
#: The slowest schedule: one evaluation per 1000 s of sample time (0 = every sample).
MIN_EVAL_RATE_HZ = 1e-3
MAX_EVAL_RATE_HZ = 1e4
#: An explicit ``reset_gap_s`` must span this many expected sample periods (a smaller gap
#: would reset the window at every sample and nothing would ever be published).
RESET_GAP_PERIODS = 5
MAX_RESET_GAP_S = 3600.0
#: The sample rate the paper's windows assume (``FeatureConfig.seconds`` = T / 200).
DEFAULT_RATE_HZ = 200.0
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1e5


def window_cells(heatmap: SlidingHeatmap, bundle: Bundle
                 ) -> tuple[NDArray[np.integer] | list[int], NDArray[np.floating] | list[float]]:
    """Return the window's non-zero cells as ``bundle.predict_window`` takes them.

    A bundle of moments forests (every shipped one, 2D and 3D) reads the window summary:
    the cells and shares as Python lists (:meth:`SlidingHeatmap.shares`, no NumPy call);
    any other bundle the arrays of :meth:`SlidingHeatmap.sparse`.
    """
    return heatmap.shares() if bundle.reads_summary else heatmap.sparse()


def schedule_problem(eval_rate_hz: float, min_fill: float, reset_gap_s: float,
                     expected_rate_hz: float = DEFAULT_RATE_HZ) -> str | None:
    """Return why a schedule is not usable (None when it is): the one validation rule.

    ``eval_rate_hz`` is 0 or in [1e-3, 1e4]; ``min_fill`` in [0, 1]; ``expected_rate_hz``
    in [1, 1e5]; ``reset_gap_s`` is 0 (the window length) or spans at least
    :data:`RESET_GAP_PERIODS` expected sample periods, at most 3600 s.
    """
    values = {'eval_rate_hz': eval_rate_hz, 'min_fill': min_fill, 'reset_gap_s': reset_gap_s,
              'expected_rate_hz': expected_rate_hz}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            return f'{name}={value!r}: use a finite number'
    if not (eval_rate_hz == 0 or MIN_EVAL_RATE_HZ <= eval_rate_hz <= MAX_EVAL_RATE_HZ):
        return (f'eval_rate_hz={eval_rate_hz!r}: use 0 (every sample) or a rate in '
                f'[{MIN_EVAL_RATE_HZ:g}, {MAX_EVAL_RATE_HZ:g}] Hz')
    if not 0.0 <= min_fill <= 1.0:
        return f'min_fill={min_fill!r}: use a share in [0, 1]'
    if not MIN_RATE_HZ <= expected_rate_hz <= MAX_RATE_HZ:
        return (f'expected_rate_hz={expected_rate_hz!r}: use a rate in '
                f'[{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz')
    shortest = RESET_GAP_PERIODS / expected_rate_hz
    if not (reset_gap_s == 0 or shortest <= reset_gap_s <= MAX_RESET_GAP_S):
        return (f'reset_gap_s={reset_gap_s!r}: use 0 (the window length) or a gap in '
                f'[{shortest:g}, {MAX_RESET_GAP_S:g}] s ({RESET_GAP_PERIODS} sample periods '
                f'at expected_rate_hz={expected_rate_hz:g}; a shorter gap resets the window '
                'at every sample)')
    return None


class OnlineDetector:
    """Sliding window, time checks, message-time schedule and the model, per sample.

    Attributes:
        config: The feature config of the window (the bundle's, with ``width``/``height``).
        enabled: When False the window keeps filling but nothing is evaluated.
        eval_rate_hz, min_fill, reset_gap_s, expected_rate_hz: The schedule (change with
            :meth:`configure`; validated by :func:`schedule_problem`).
        counts: The counters (:class:`DetectorCounts`).
        threshold: ``detected = score > threshold``; None: the bundle's (see
            :attr:`Bundle.threshold <gaze_object_detector.core.bundle.Bundle.threshold>`).
        flag_filter: The minimum-duration filter of the flag, None: none.
    """

    def __init__(self, bundle: Bundle, width: int | None = None, height: int | None = None,
                 eval_rate_hz: float = 0.0, min_fill: float = 1.0, reset_gap_s: float = 0.0,
                 expected_rate_hz: float = DEFAULT_RATE_HZ, threshold: float | None = None,
                 flag_filter: FlagFilter | None = None) -> None:
        """Create an empty window for ``bundle``.

        Args:
            bundle: The models and their feature config.
            width: Scene width in pixels (default: the bundle's); gaze is binned and boxes
                scaled relative to it.
            height: Scene height in pixels (default: the bundle's).
            eval_rate_hz: Evaluations per second of sample time; 0 = every valid sample.
            min_fill: Minimum filled share of the window before evaluating.
            reset_gap_s: A jump in sample time longer than this resets the window;
                0 = the window length.
            expected_rate_hz: The tracker's sample rate: gaps in the sample timeline longer
                than 1.5 periods count as ``missed`` samples; the shortest ``reset_gap_s``.
            threshold: Operating threshold (None: the bundle's stored one, else the model's
                own rule).
            flag_filter: Filter the flag with this (None: publish the raw flag).

        Raises:
            FeatureConfigError: a schedule outside :func:`schedule_problem`'s rule.
        """
        cfg = bundle.config
        self.bundle = bundle
        self.config = dataclasses.replace(cfg, width=cfg.width if width is None else width,
                                          height=cfg.height if height is None else height)
        self.width, self.height = self.config.width, self.config.height
        self.heatmap = SlidingHeatmap(self.config)
        ev = self.config.events
        self.events = None if ev is None else SlidingEvents(ev, self.config.window,
                                                            self.config.window_s,
                                                            self.config.dims == 3)
        self._3d = self.config.dims == 3
        self.enabled = True
        self.eval_rate_hz, self.min_fill, self.reset_gap_s = 0.0, 1.0, 0.0
        self.expected_rate_hz = DEFAULT_RATE_HZ
        self._period_ns = self._gap_ns = self.sample_period_ns = 0
        self.configure(eval_rate_hz=eval_rate_hz, min_fill=min_fill, reset_gap_s=reset_gap_s,
                       expected_rate_hz=expected_rate_hz)
        self._t_prev: int | None = None
        self._t_eval: int | None = None
        self.counts = DetectorCounts()
        self.threshold, self.flag_filter = threshold, flag_filter
        self._t_flag = 0   # the time the flag filter is fed (the window's newest sample)

    def configure(self, eval_rate_hz: float | None = None, min_fill: float | None = None,
                  reset_gap_s: float | None = None,
                  expected_rate_hz: float | None = None) -> None:
        """Change the schedule (None keeps a value); takes effect at the next sample.

        Raises:
            FeatureConfigError: the schedule breaks :func:`schedule_problem` (nothing is
                changed then).
        """
        new = (self.eval_rate_hz if eval_rate_hz is None else eval_rate_hz,
               self.min_fill if min_fill is None else min_fill,
               self.reset_gap_s if reset_gap_s is None else reset_gap_s,
               self.expected_rate_hz if expected_rate_hz is None else expected_rate_hz)
        problem = schedule_problem(*new)
        if problem is not None:
            raise FeatureConfigError(problem)
        self.eval_rate_hz, self.min_fill, self.reset_gap_s, self.expected_rate_hz = (
            float(v) for v in new)
        rate = self.eval_rate_hz
        self._period_ns = 0 if rate <= 0 else int(round(NS_PER_S / rate))
        self.sample_period_ns = int(round(NS_PER_S / self.expected_rate_hz))
        gap_s = self.reset_gap_s if self.reset_gap_s > 0 else max(
            self.config.seconds, RESET_GAP_PERIODS / self.expected_rate_hz)
        self._gap_ns = int(round(gap_s * NS_PER_S))

    @property
    def gap_ns(self) -> int:
        """The time jump (ns) beyond which the window is reset."""
        return self._gap_ns

    def push(self, t_ns: int, x: float, y: float, z: float = math.nan) -> Pushed:
        """Add one sample; return what happened to it (with the detection when evaluated).

        Args:
            t_ns: The sample's time in ns (message stamp).
            x: Scene x in pixels.
            y: Scene y in pixels.
            z: Depth in metres (NaN without depth; a 3D model drops such samples).
        """
        counts = self.counts
        counts.received += 1
        prev = self._t_prev
        jump = 0
        if prev is not None:
            if t_ns < prev and prev - t_ns <= self._gap_ns:
                counts.out_of_order += 1
                return PUSHED[Outcome.OUT_OF_ORDER]
            step = t_ns - prev
            if abs(step) > self._gap_ns:
                self._reset()
                jump = step
            elif 2 * step > 3 * self.sample_period_ns:
                counts.missed += int(round(step / self.sample_period_ns)) - 1
        self._t_prev = t_ns
        events = self.events
        if not self.heatmap.push(t_ns, x, y, z):
            if events is not None:
                events.push_invalid()
            counts.invalid += 1
            outcome = Outcome.INVALID
            if self._3d and math.isfinite(x) and math.isfinite(y):
                counts.no_depth += 1
                outcome = Outcome.NO_DEPTH
            return Pushed(outcome, None, jump) if jump else PUSHED[outcome]
        if events is not None:
            events.push(t_ns, x, y, z)
        if not (0.0 <= x <= self.width and 0.0 <= y <= self.height):
            counts.clamped += 1
        if not self.enabled or self.heatmap.fill < self.min_fill or (
                self._period_ns and self._t_eval is not None
                and t_ns - self._t_eval < self._period_ns):
            return Pushed(Outcome.KEPT, None, jump) if jump else PUSHED[Outcome.KEPT]
        self._t_eval = t_ns
        return Pushed(Outcome.EVALUATED, self.evaluate(), jump)

    def reset(self) -> None:
        """Start over, as for a new recording: :meth:`_reset`, and no sample time kept.

        The next sample is then the first (no time check against the last one).
        """
        self._reset()
        self._t_prev = None

    def _reset(self) -> None:
        """Empty the window (a time jump): heatmap, events, schedule, the flag's history."""
        self.heatmap.reset()
        if self.events is not None:
            self.events.reset()
        if self.flag_filter is not None:
            self.flag_filter.reset()
        self._t_eval = None
        self.counts.resets += 1

    def evaluate(self) -> Detection:
        """Run the model on the current window (the schedule is not consulted).

        The regressor runs only for a window whose (filtered) flag is on: a box is
        published with no other.
        """
        heatmap, events = self.heatmap, self.events
        idx, val = window_cells(heatmap, self.bundle)
        self._t_flag = heatmap.t_last or 0
        score, detected, box = self.bundle.predict_window(
            idx, val, None if events is None else events.features(), self.threshold,
            self._filtered)
        counts = self.counts
        counts.evaluations += 1
        pixels = None
        if detected:
            counts.detections += 1
            if box is not None:
                pixels = self.clamp_box(float(box[0]), float(box[1]), float(box[2]),
                                        float(box[3]))
            if pixels is None:
                counts.bad_boxes += 1
        t_first, t_last = heatmap.t_first, heatmap.t_last
        return Detection(stamp_ns=t_last if t_last is not None else 0,
                         window_start_ns=t_first if t_first is not None else 0,
                         detected=detected, score=float(score), box=pixels,
                         samples=len(heatmap))

    def clamp_box(self, cx: float, cy: float, bw: float,
                  bh: float) -> tuple[float, float, float, float] | None:
        """Normalised ``(cx, cy, w, h)`` to pixel corners clamped to the image (None if NaN)."""
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(bw)
                and math.isfinite(bh)):
            return None
        w, h = float(self.width), float(self.height)
        half_w, half_h = abs(bw) / 2.0, abs(bh) / 2.0
        x1 = min(max((cx - half_w) * w, 0.0), w)
        x2 = min(max((cx + half_w) * w, 0.0), w)
        y1 = min(max((cy - half_h) * h, 0.0), h)
        y2 = min(max((cy + half_h) * h, 0.0), h)
        return x1, y1, x2, y2

    def counters(self) -> dict[str, int]:
        """All counters by name (a snapshot of :attr:`counts`, for diagnostics)."""
        return dataclasses.asdict(self.counts)

    def _filtered(self, raw: bool, score: float) -> bool:
        """Return the published flag: the raw one (and its score) through the filter."""
        self.counts.raw_detections += raw
        flt = self.flag_filter
        if flt is None:
            return raw
        t = self.bundle.threshold if self.threshold is None else self.threshold
        return flt.update(self._t_flag, raw, score, DEFAULT_THRESHOLD if t is None else t)

    def set_operating(self, threshold: float, min_on_s: float, min_off_s: float) -> None:
        """Set threshold and filter from settings (:func:`check_operating`); keeps its state.

        ``threshold`` -1 or NaN: the bundle's stored threshold.
        """
        for name, value in (('threshold', threshold), ('min_on_s', min_on_s),
                            ('min_off_s', min_off_s)):
            check_operating(name, value)
        self.threshold = operating_threshold(threshold)
        if self.flag_filter is None:
            self.flag_filter = FlagFilter.from_dict({  # the bundle's tau_s, hysteresis
                **self.bundle.flag_filter, 'min_on_s': min_on_s, 'min_off_s': min_off_s})
        else:
            self.flag_filter.min_on_ns = int(round(float(min_on_s) * 1e9))
            self.flag_filter.min_off_ns = int(round(float(min_off_s) * 1e9))

    def operating_values(self) -> dict[str, str]:
        """Return the operating point and raw detections by name (for diagnostics)."""
        t = self.bundle.threshold if self.threshold is None else self.threshold
        flt = self.flag_filter.to_dict() if self.flag_filter is not None else None
        return {'threshold': "the model's rule" if t is None else f'{t:g}',
                'flag filter min_on_s / min_off_s': 'off' if flt is None else
                f'{flt["min_on_s"]:g} / {flt["min_off_s"]:g}',
                'flag filter tau_s / hysteresis': 'off' if flt is None else
                f'{flt["tau_s"]:g} / {flt["hysteresis"]:g}',
                'raw detections (before the flag filter)': str(self.counts.raw_detections)}


#: Settings of the operating point (the node's run-time parameters of that name).
OPERATING = ('threshold', 'min_on_s', 'min_off_s')


def check_operating(name: str, value: object) -> None:
    """Check one operating setting (other names pass).

    ``threshold``: see :func:`operating_threshold`; ``min_on_s`` / ``min_off_s``: a float,
    seconds in [0, 3600].

    Raises:
        GazeDetectorError: naming the value and what is allowed.
    """
    if name == 'threshold':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise GazeDetectorError(f'threshold={value!r}: use a number')
        operating_threshold(value)
    elif name in ('min_on_s', 'min_off_s') and not (
            isinstance(value, float) and math.isfinite(value) and 0.0 <= value <= 3600.0):
        raise GazeDetectorError(f'{name}={value!r}: use a number of seconds in [0, 3600]')


def check_resolution(config: FeatureConfig, width: int, height: int, allow: bool,
                     path: str | PathLike[str] | None) -> str | None:
    """Refuse a bundle trained at another resolution than the camera's, unless ``allow``.

    Returns:
        None when they match, else (allowed) the warning to give once.

    Raises:
        BundleError: ``config`` (the bundle's) is not ``width`` x ``height`` and not allow.
    """
    if (width, height) == (config.width, config.height):
        return None
    if not allow:
        raise BundleError(
            f'bundle {path} was trained at {config.width}x{config.height} px but the camera '
            f'is {width}x{height}: use a bundle of this camera (model_path "" picks the '
            'shipped one) or allow the mismatch (allow_resolution_mismatch / '
            '--allow-resolution-mismatch; gaze is then binned relative to the camera)')
    return (f'resolution mismatch allowed: gaze is binned relative to {width}x{height} (boxes '
            f'scaled to it) but bundle {path} was trained at {config.width}x{config.height}; '
            'check its detections on your data')


def operating_threshold(value: float) -> float | None:
    """Map a ``threshold`` setting to :attr:`OnlineDetector.threshold`.

    -1 or NaN mean "the bundle's stored threshold" (None); a number in [0, 1] is itself.

    Raises:
        GazeDetectorError: any other value.
    """
    value = float(value)
    if math.isnan(value) or value == -1.0:
        return None
    if not 0.0 <= value <= 1.0:
        raise GazeDetectorError(f'threshold={value!r}: use a score in [0, 1], or -1 (or NaN) '
                                "for the bundle's stored threshold")
    return value
