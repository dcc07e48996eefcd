"""Allowed ranges of numbers given by users: options, and numbers read from import sources.

One :class:`NumberRule` per kind of number, applied in one place whether the number comes from
a command-line option (the rule is the option's argparse ``type``) or from a file (an
importer calls :meth:`NumberRule.check` with the file and line). NaN and infinities are
never allowed; integer rules take integers only (``12``, not ``12.0``: no float rounding),
bounded so that NumPy's int64 arithmetic on them cannot overflow. Stdlib only.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
from typing import cast, TypeVar

from gaze_object_detector.core.errors import GazeDetectorError

_V = TypeVar('_V')


def _text(value: float) -> str:
    return f'{value:,}'.replace(',', '_') if isinstance(value, int) and abs(value) >= 10 ** 6 \
        else f'{value:g}' if isinstance(value, float) else str(value)


@dataclasses.dataclass(frozen=True)
class NumberRule:
    """A range of allowed numbers: ``[lo, hi]`` (``lo`` excluded with ``lo_open``).

    ``extra`` lists single values allowed besides the range (``0`` for "off", ``-1`` for
    "all"). ``integer`` rules take whole numbers written as integers (``12``, not ``12.0``).
    """

    lo: float
    hi: float
    integer: bool = False
    lo_open: bool = False
    extra: tuple[int, ...] = ()

    def describe(self) -> str:
        """Describe the allowed values in words, e.g. ``an integer in [2, 100] or 0``."""
        kind = 'an integer' if self.integer else 'a number'
        left = '(' if self.lo_open else '['
        text = f'{kind} in {left}{_text(self.lo)}, {_text(self.hi)}]'
        return text + ''.join(f' or {v}' for v in self.extra)

    def allows(self, value: object) -> bool:
        """Whether ``value`` (already a number) follows the rule."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return False
        if self.integer and not isinstance(value, numbers.Integral):
            return False
        number = cast(float, value)   # any Real (NumPy's too), compared as is: no float()
        if number in self.extra:
            return True
        if not math.isfinite(number):
            return False
        above = number > self.lo if self.lo_open else number >= self.lo
        return bool(above and number <= self.hi)

    def check(self, value: _V, what: str) -> _V:
        """Return ``value`` if allowed; else raise GazeDetectorError naming ``what``."""
        if not self.allows(value):
            raise GazeDetectorError(f'{what}: {str(value)[:40]!s} is not {self.describe()}')
        return value

    def parse(self, text: str) -> int | float:
        """Parse ``text`` by the rule; raise ValueError with the reason."""
        text = str(text).strip()
        try:
            value: int | float = int(text) if self.integer else float(text)
        except ValueError:
            raise ValueError(f'{text[:40]!r} is not {self.describe()}') from None
        if not self.allows(value):
            raise ValueError(f'{text[:40]!r} is not {self.describe()}')
        return value

    def __call__(self, text: str) -> int | float:
        """Argparse ``type``: the parsed number, or an ArgumentTypeError with the reason."""
        try:
            return self.parse(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None


#: Counts and sizes (windows, grids, recordings, queue depths, ...).
POSITIVE_INT = NumberRule(1, 1_000_000, integer=True)
#: Durations, rates, sizes in physical units.
POSITIVE = NumberRule(0, 1e9, lo_open=True)
#: Random seeds (NumPy's and scikit-learn's ``random_state`` take 32 bits).
SEED = NumberRule(0, 2 ** 32 - 1, integer=True)
#: Cross-validation folds.
FOLDS = NumberRule(2, 100, integer=True)
#: ``train --cv``: folds, or 0 for none.
FOLDS_OR_OFF = NumberRule(2, 100, integer=True, extra=(0,))
#: Parallel jobs (joblib): a count, or -1 for every CPU.
JOBS = NumberRule(1, 1024, integer=True, extra=(-1,))
#: Bundle size limits in MB: at least one byte (a smaller limit would be 0 bytes, which
#: readers took for 'no limit given' and replaced by the default).
MEGABYTES = NumberRule(1e-6, 1e6)
#: Probabilities, confidences, operating thresholds.
UNIT = NumberRule(0, 1)
#: Pixel margins.
PIXELS = NumberRule(0, 65536)
#: Scene image sides in pixels (``data.recording.MAX_SIDE_PX``).
SIDE_PX = NumberRule(1, 65536, integer=True)
#: Pixels of one scene image that is rendered or decoded (8K, 7680 x 4320: 100 MB as RGB).
#: Larger is refused before any memory is taken (a bag's 100000 x 100000 asked for 28 GiB).
SCENE_PIXELS = NumberRule(1, 7680 * 4320, integer=True)
#: Number of the first scene frame in an annotation file (usually 0 or 1).
FRAME_BASE = NumberRule(0, 2 ** 31, integer=True)
#: Fraction of simulated frames with an object.
SHARE = NumberRule(0, 1, lo_open=True)
#: ROS 2 domain ids (rmw's range on Linux).
DOMAIN_ID = NumberRule(0, 232, integer=True)
#: The detector's ``eval_rate_hz``: 0 (every sample) or 0.001 .. 10,000 Hz
#: (``core.detector.schedule_problem``'s rule).
EVAL_RATE_HZ = NumberRule(0.001, 10000, extra=(0,))
#: Minutes of one simulated recording (at most 10 h: 7.2 million gaze samples at 200 Hz).
#: The simulator's own rule too (``data.simulate.simulation.check_parameters``), so every
#: minutes option (simulate, learning-curve) is refused by argparse, naming the option.
MINUTES = NumberRule(0.1, 600)
#: Minutes of target data per point of the learning curve (0 = the unadapted bundle).
MINUTES_OR_ZERO = NumberRule(MINUTES.lo, MINUTES.hi, extra=(0,))
#: ``adapt --weight`` / ``learning-curve --weights``: how many prior windows one user window
#: counts. A sample weight (no rows copied); methods without sample weights repeat rows,
#: bounded by ``learning.weighting.MAX_REPEAT_BYTES``.
USER_WEIGHT = NumberRule(1, 1_000_000, integer=True)
