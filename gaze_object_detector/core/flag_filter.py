"""The filter on the detector's flag: score smoothing, hysteresis, minimum durations.

The raw flag (``score > threshold`` per window) can flicker several times a second inside
one episode of looking at an object. :class:`FlagFilter` has three stages, each off at 0:

1. ``tau_s``: an exponential moving average of the score with time constant ``tau_s``
   seconds, time-aware (a step of ``dt`` weighs the new score by ``1 - exp(-dt / tau_s)``),
   so irregular evaluation spacing (every sample online, every k-th window offline, a gap)
   gives the same smoothing per second;
2. ``hysteresis``: the smoothed score must rise above ``threshold + hysteresis`` to turn the
   stage's flag on and fall to ``threshold - hysteresis`` or below to turn it off;
3. ``min_on_s`` / ``min_off_s``: a change is published only once the flag of stage 2 has
   held its new value that long.

With ``tau_s = hysteresis = 0`` stage 2 is the raw flag the caller passes (exactly the
filter of bundles stored before the first two stages existed); with all four 0 the raw
flag passes through. A time step backwards (a replayed or restarted stream) resets it.
Pure Python; the node (``OnlineDetector``) and the evaluation (``learning.operating``) use
the same class. Defaults are chosen on training folds (``learning.operating``) and stored
in a bundle's metadata as ``flag_filter``.
"""

from __future__ import annotations

from collections.abc import Iterable
import math
from pathlib import Path
from typing import Any

from gaze_object_detector.core.errors import BundleError
import numpy as np

#: Keys of ``flag_filter`` metadata, their upper limits; every one >= 0, absent = 0.
LIMITS = {'min_on_s': 3600.0, 'min_off_s': 3600.0, 'tau_s': 3600.0, 'hysteresis': 1.0}

#: The threshold of the classifier's own rule (``score > 0.5``) when no threshold is set.
DEFAULT_THRESHOLD = 0.5


def check_threshold(value: Any, path: Path | str | None = None) -> float | None:
    """Return a bundle's threshold as a float (None stays None).

    Raises:
        BundleError: not a finite number.
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value):
        raise BundleError(f'bundle {path or "(in memory)"}: threshold must be a finite '
                          f'number or absent, got {value!r:.80}')
    return float(value)


def _problem(name: str, value: Any) -> str | None:
    """Why ``value`` is not a valid setting ``name`` of :data:`LIMITS` (None: it is)."""
    limit = LIMITS[name]
    unit = 'a number of seconds' if name != 'hysteresis' else 'a score difference'
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value) or not 0.0 <= float(value) <= limit:
        return f'{name} must be {unit} in [0, {limit:g}], got {value!r:.80}'
    return None


def check_filter_spec(spec: Any, path: Path | str | None = None) -> None:
    """Check ``flag_filter`` metadata: absent, or a mapping of :data:`LIMITS` keys.

    Raises:
        BundleError: not a mapping, or a value outside its range (each key may be absent).
    """
    if spec is None:
        return
    where = f'bundle {path or "(in memory)"}: flag_filter'
    if not isinstance(spec, dict):
        raise BundleError(f'{where} must be {{"min_on_s": s, "min_off_s": s, "tau_s": s, '
                          f'"hysteresis": h}}, got {spec!r:.120}')
    for name in LIMITS:
        problem = _problem(name, spec.get(name, 0.0))
        if problem is not None:
            raise BundleError(f'{where}: {problem}')


class FlagFilter:
    """Smoothing, hysteresis and minimum durations: ``update(t_ns, detected, score, t)``.

    Args:
        min_on_s: Seconds the flag must stay True before the output turns True (>= 0).
        min_off_s: Seconds the flag must stay False before the output turns False.
        tau_s: Time constant of the score's moving average, seconds (0: none).
        hysteresis: Half-width of the band around the threshold, score units (0: none).

    Raises:
        ValueError: a value outside :data:`LIMITS`, naming it.
    """

    def __init__(self, min_on_s: float = 0.0, min_off_s: float = 0.0, tau_s: float = 0.0,
                 hysteresis: float = 0.0) -> None:
        """Check and store the settings."""
        for name, value in (('min_on_s', min_on_s), ('min_off_s', min_off_s),
                            ('tau_s', tau_s), ('hysteresis', hysteresis)):
            problem = _problem(name, value)
            if problem is not None:
                raise ValueError(f'flag filter {problem}')
        self.min_on_ns = int(round(float(min_on_s) * 1e9))
        self.min_off_ns = int(round(float(min_off_s) * 1e9))
        self.tau_s = float(tau_s)
        self.hysteresis = float(hysteresis)
        self.reset()

    @classmethod
    def from_dict(cls, spec: dict[str, Any] | None) -> FlagFilter:
        """Build from bundle metadata ``flag_filter`` (None or absent keys: 0)."""
        spec = spec or {}
        return cls(*(float(spec.get(name, 0.0)) for name in LIMITS))

    def to_dict(self) -> dict[str, float]:
        """Return the settings, as stored in bundle metadata."""
        return {'min_on_s': self.min_on_ns / 1e9, 'min_off_s': self.min_off_ns / 1e9,
                'tau_s': self.tau_s, 'hysteresis': self.hysteresis}

    @property
    def uses_score(self) -> bool:
        """Whether stages 1-2 are on (the score, not only the raw flag, is read)."""
        return self.tau_s > 0.0 or self.hysteresis > 0.0

    def reset(self) -> None:
        """Forget the history: the output is False until the flag holds True long enough."""
        self.state = False
        self.smoothed: float | None = None  # stage 1's average
        self.high = False  # stage 2's flag
        self._since: int | None = None  # time stage 2's flag first differed from the state
        self._last: int | None = None

    def _level(self, t: int, score: float, threshold: float) -> bool:
        """Stages 1 and 2: the flag of the smoothed score against the band."""
        if math.isfinite(score):
            avg = self.smoothed
            if avg is None or self.tau_s <= 0.0 or self._last is None:
                avg = score
            else:
                avg += (1.0 - math.exp((self._last - t) / (self.tau_s * 1e9))) * (score - avg)
            self.smoothed = avg
        avg = self.smoothed
        if avg is not None:
            self.high = avg > threshold - self.hysteresis if self.high else \
                avg > threshold + self.hysteresis
        return self.high

    def update(self, t_ns: int, detected: bool, score: float = math.nan,
               threshold: float = DEFAULT_THRESHOLD) -> bool:
        """Feed one evaluation at time ``t_ns``; return the filtered flag.

        Args:
            t_ns: Its time in ns.
            detected: The raw flag (``score > threshold``), used as stage 2's flag when
                ``tau_s`` and ``hysteresis`` are 0.
            score: The classifier's score (read when :attr:`uses_score`; a non-finite
                score keeps the average).
            threshold: The operating threshold the score is compared with.
        """
        t = int(t_ns)
        if self._last is not None and t < self._last:
            self.reset()
        flag = self._level(t, float(score), float(threshold)) if self.uses_score \
            else bool(detected)
        self._last = t
        if flag == self.state:
            self._since = None
            return self.state
        if self._since is None:
            self._since = t
        need = self.min_off_ns if self.state else self.min_on_ns
        if t - self._since >= need:
            self.state = flag
            self._since = None
        return self.state

    def run(self, t_ns: Iterable[int], detected: Iterable[bool],
            score: Iterable[float] | None = None,
            threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
        """Filter a whole sequence from a fresh state (resets first); a bool array.

        ``score`` (one per evaluation) is needed when :attr:`uses_score`.

        Raises:
            ValueError: the filter reads the score and none was given.
        """
        self.reset()
        if score is None:
            if self.uses_score:
                raise ValueError('flag filter with tau_s or hysteresis > 0 needs the scores')
            return np.array([self.update(t, d) for t, d in zip(t_ns, detected)], dtype=bool)
        return np.array([self.update(t, d, s, threshold)
                         for t, d, s in zip(t_ns, detected, score)], dtype=bool)
