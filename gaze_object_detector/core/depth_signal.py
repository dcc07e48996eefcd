"""Whether a gaze stream's depth (z) is usable by a 3D bundle: offline and online.

A 3D bundle bins gaze in depth too, so it needs a depth that follows the gaze. Trackers
give three kinds of depth:

* ``'none'``: no finite positive z at all (Pupil Invisible; Neon without eye state).
* ``'constant'``: a depth that does not follow the gaze. Pupil Core's monocular mapper
  reports a near-constant distance (a real 86 s recording: 534-633 mm p5-p95, a spread of
  about 0.05 in log depth); a simulated mapper stream is the true-free constant with
  +-8 % noise (standard deviation of log depth 0.046).
* ``'varying'``: a depth that follows what the wearer looks at (binocular vergence, the
  simulator's ``clean`` and ``vergence`` models): across a table or a room, the log depth
  spreads by 0.2 and more.

The measure is the **spread**: the standard deviation of the natural log of the finite
positive depths over a long horizon (log, so a near and a far scene are judged by the same
relative rule). :func:`depth_kind` applies it to a whole stream (offline);
:class:`DepthWatch` keeps it per sample in O(1), with plain floats (no NumPy call per
sample), and says at any time whether the depth is usable, with hysteresis so the answer
does not flap. Pure: NumPy and the standard library.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ['CONSTANT_SPREAD', 'DEPTH_KINDS', 'DepthWatch', 'depth_kind', 'depth_spread',
           'MIN_DEPTH_SAMPLES', 'MIN_SHARE_OFF', 'MIN_SHARE_ON', 'SHARE_HORIZON',
           'SPREAD_HORIZON', 'SPREAD_OFF', 'SPREAD_ON']

#: The kinds of depth, in :func:`depth_kind`'s vocabulary.
DEPTH_KINDS = ('none', 'constant', 'varying')
#: Below this spread (standard deviation of log depth) the depth does not follow the gaze:
#: about twice a monocular mapper's (0.046 simulated at +-8 %, about 0.05 real), a third of
#: the smallest spread a scene across a table gives (0.3: 0.4-1.2 m).
CONSTANT_SPREAD = 0.10
#: Online hysteresis around :data:`CONSTANT_SPREAD`: usable from above ``SPREAD_ON``, no
#: longer usable below ``SPREAD_OFF`` (a mapper's estimate wanders by about +-0.01 over a
#: horizon, a scene's by more, so +-0.02 keeps either from flapping).
SPREAD_ON = 0.12
SPREAD_OFF = 0.08
#: Samples in the spread's exponential horizon: 1000 (5 s at 200 Hz, 8.3 s at 120 Hz):
#: long enough that fixations on a single object (a few hundred ms to seconds of one
#: depth) do not make a varying stream look constant (the simulated walk and tabletop never
#: switch off in 2 min at 600 to 2000), short enough that a stream whose depth turns
#: constant is noticed in about 6 horizons (the variance decays by e per horizon).
SPREAD_HORIZON = 1000
#: Samples in the exponential horizon of the share of samples with depth: 200 (1 s at
#: 200 Hz), so a stream that loses its depth is noticed within about a window (T = 300).
SHARE_HORIZON = 200
#: Depth usable only while this share of recent samples has depth; no longer below
#: ``MIN_SHARE_OFF``. From no depth, the share climbs past 0.9 after about 460 samples
#: with depth, so a 3D window (T = 300) is full of new samples when it is used again.
MIN_SHARE_ON = 0.9
MIN_SHARE_OFF = 0.5
#: A stream must have this many samples with depth before its spread is trusted (1 s at
#: 200 Hz; the estimate of the first samples is noise).
MIN_DEPTH_SAMPLES = 200


def _positive_log_depth(z: ArrayLike) -> np.ndarray:
    """Return the natural log of the finite positive depths of ``z`` (1D, float64)."""
    arr = np.asarray(z, dtype=np.float64).ravel()
    good = arr[np.isfinite(arr) & (arr > 0.0)]
    return np.log(good)


def depth_spread(z: ArrayLike) -> float:
    """Return the spread of ``z``: the standard deviation of its log depth (NaN: no depth).

    Only finite positive values count; NaN when there is none.
    """
    logs = _positive_log_depth(z)
    if logs.size == 0:
        return math.nan
    return float(np.std(logs))


def depth_kind(z: ArrayLike) -> str:
    """Say what kind of depth a whole stream has: ``'none'``, ``'constant'`` or ``'varying'``.

    ``'none'``: no finite positive z; ``'constant'``: its :func:`depth_spread` is below
    :data:`CONSTANT_SPREAD` (the depth does not follow the gaze); else ``'varying'``.
    """
    spread = depth_spread(z)
    if math.isnan(spread):
        return 'none'
    return 'constant' if spread < CONSTANT_SPREAD else 'varying'


class DepthWatch:
    """Per-sample watcher of a stream's depth: says whether a 3D bundle can use it now.

    :meth:`push` takes the z of each gaze sample that has a gaze point (finite x and y;
    a sample without one says nothing about depth, so a blink or a tracking loss does not
    count as lost depth), NaN or <= 0 meaning no depth, in O(1) with floats only. It
    keeps the share of recent samples with depth (horizon :data:`SHARE_HORIZON`) and the
    exponentially weighted mean and variance of log depth over the samples with depth
    (horizon :data:`SPREAD_HORIZON`; a running mean until that many samples have come).
    The depth becomes usable when at least :data:`MIN_DEPTH_SAMPLES` samples had depth,
    the share is at least :data:`MIN_SHARE_ON` and the spread above :data:`SPREAD_ON`; it
    stops being usable when the share falls below :data:`MIN_SHARE_OFF` or the spread
    below :data:`SPREAD_OFF`.

    Attributes:
        usable: The current answer (starts False: nothing is known yet).
        switches: How often ``usable`` changed.
    """

    __slots__ = ('usable', 'switches', '_n', '_share', '_mean', '_var')

    def __init__(self) -> None:
        """Start with no samples: depth not usable."""
        self.usable = False
        self.switches = 0
        self._n = 0          # samples with depth so far
        self._share = 0.0    # EW share of samples with depth
        self._mean = 0.0     # EW mean of log depth
        self._var = 0.0      # EW variance of log depth

    def reset(self) -> None:
        """Forget everything (a new stream): depth not usable."""
        self.__init__()   # type: ignore[misc]

    def push(self, z: float) -> bool:
        """Take the next sample's depth; return :attr:`usable` after it."""
        if z > 0.0 and z != math.inf:   # False for NaN
            self._share += (1.0 - self._share) / SHARE_HORIZON
            n = self._n = self._n + 1
            alpha = 1.0 / n if n < SPREAD_HORIZON else 1.0 / SPREAD_HORIZON
            delta = math.log(z) - self._mean
            self._mean += alpha * delta
            self._var = (1.0 - alpha) * (self._var + alpha * delta * delta)
        else:
            self._share -= self._share / SHARE_HORIZON
        usable = self.usable
        if usable:
            if self._share < MIN_SHARE_OFF or self._var < SPREAD_OFF * SPREAD_OFF:
                self.usable = False
                self.switches += 1
        elif (self._n >= MIN_DEPTH_SAMPLES and self._share >= MIN_SHARE_ON
              and self._var > SPREAD_ON * SPREAD_ON):
            self.usable = True
            self.switches += 1
        return self.usable

    @property
    def spread(self) -> float:
        """Return the current standard deviation of log depth (NaN before any depth)."""
        return math.sqrt(self._var) if self._n else math.nan

    @property
    def share(self) -> float:
        """The current share of recent samples with depth."""
        return self._share

    @property
    def kind(self) -> str:
        """The current kind, in :func:`depth_kind`'s words (by :data:`CONSTANT_SPREAD`).

        ``'none'`` also while the share of recent samples with depth is below
        :data:`MIN_SHARE_OFF`.
        """
        if self._n == 0 or self._share < MIN_SHARE_OFF:
            return 'none'
        return 'constant' if self._var < CONSTANT_SPREAD * CONSTANT_SPREAD else 'varying'

    @property
    def reason(self) -> str:
        """Why the depth is (not) usable, in words for a log line or diagnostics."""
        if self.usable:
            return f'depth follows the gaze (spread {self.spread:.3f} of log depth)'
        if self._n == 0 or self._share < MIN_SHARE_ON:
            return f'no depth ({self._share:.0%} of recent samples have one)'
        if self._n < MIN_DEPTH_SAMPLES:
            return f'not enough depth yet ({self._n} of {MIN_DEPTH_SAMPLES} samples)'
        return (f'constant depth (spread {self.spread:.3f} of log depth, under '
                f'{SPREAD_ON:g} to use it)')
