"""A 3D detector that lets its 2D sibling answer while the gaze has no usable depth.

A 3D bundle bins gaze in depth, so without depth (Pupil Invisible, Neon without eye state)
it drops every sample, and on a depth that does not follow the gaze (Pupil Core's
monocular mapper) it answers the wrong way round. :class:`DepthFallback` holds the 3D
:class:`~gaze_object_detector.core.detector.OnlineDetector` and one of the 2D sibling
bundle of the same camera, feeds both every sample (each heatmap update is O(1), so both
windows are always current) and evaluates only the one in use: the 3D one while
:class:`~gaze_object_detector.core.depth_signal.DepthWatch` says the depth is usable,
else the 2D one. At a switch the newly used detector's flag filter starts over. So each
answer is exactly the used bundle's offline answer on the same window
(``test/test_depth_fallback.py``).

It offers the part of ``OnlineDetector``'s interface the node uses (``push``,
``configure``, ``enabled``, ``set_operating``, ``operating_values``, ``counts``,
``gap_ns``, ``heatmap``, ``config``). Pure: NumPy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from gaze_object_detector.core.bundle import Bundle, DEFAULT_MAX_BYTES, load_bundle
from gaze_object_detector.core.depth_signal import DepthWatch
from gaze_object_detector.core.detection import DetectorCounts, Outcome, Pushed
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.errors import BundleError, FeatureConfigError
from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
import numpy as np
from numpy.typing import NDArray

__all__ = ['check_pair', 'DepthFallback', 'load_fallback', 'usable_mask']

#: The counters that count samples (the 2D detector sees every sample with a gaze point,
#: so its are the stream's); the others count evaluations and are summed over both.
_SAMPLE_COUNTS = ('received', 'invalid', 'out_of_order', 'clamped', 'resets', 'missed')
_WINDOW_COUNTS = ('evaluations', 'detections', 'raw_detections', 'bad_boxes')


class DepthFallback:
    """The 3D detector and its 2D sibling's: the 2D one answers while depth is unusable.

    Attributes:
        primary: The 3D detector.
        fallback: The 2D detector of the same camera.
        watch: Says whether the depth is usable (fed the z of every sample with a gaze
            point).
        active: The detector in use (starts with ``fallback``: nothing is known of the
            depth yet).
        fallback_windows: Windows answered by ``fallback``.
        no_depth: Samples without depth dropped while ``primary`` was in use (before the
            watch noticed the depth had gone).
    """

    def __init__(self, primary: OnlineDetector, fallback: OnlineDetector) -> None:
        """Pair ``primary`` (3D) with ``fallback`` (2D, the same image size).

        Raises:
            FeatureConfigError: ``primary`` is not 3D, ``fallback`` not 2D, or their image
                sizes differ.
        """
        if primary.config.dims != 3 or fallback.config.dims != 2:
            raise FeatureConfigError(
                f'depth fallback: the primary bundle must be 3D and the fallback 2D (got '
                f'{primary.config.dims}D and {fallback.config.dims}D)')
        size, other = (primary.width, primary.height), (fallback.width, fallback.height)
        if size != other:
            raise FeatureConfigError(
                f'depth fallback: the 2D bundle bins gaze at {other[0]}x{other[1]} px but the '
                f'3D one at {size[0]}x{size[1]}: use a 2D bundle of the same camera')
        self.primary, self.fallback = primary, fallback
        self.watch = DepthWatch()
        self._enabled = primary.enabled
        self.active = fallback
        primary.enabled = False
        fallback.enabled = self._enabled
        self.fallback_windows = 0
        self.no_depth = 0

    @property
    def using_fallback(self) -> bool:
        """Whether the 2D detector is the one in use."""
        return self.active is self.fallback

    def push(self, t_ns: int, x: float, y: float, z: float = math.nan) -> Pushed:
        """Add one sample to both detectors; return what the one in use did with it.

        The watch takes the sample's depth first (only when x and y are finite), so the
        sample that makes the depth usable (or not) is already answered by the detector
        it chose.
        """
        if x - x == 0.0 and y - y == 0.0:   # finite x and y (NaN or inf: not)
            if self.watch.push(z) is self.using_fallback:
                self._switch()
        active = self.active
        if active is self.fallback:
            self.primary.push(t_ns, x, y, z)
            pushed = active.push(t_ns, x, y, z)
            if pushed.detection is not None:
                self.fallback_windows += 1
            return pushed
        self.fallback.push(t_ns, x, y, z)
        pushed = active.push(t_ns, x, y, z)
        if pushed.outcome is Outcome.NO_DEPTH:
            self.no_depth += 1
        return pushed

    def _switch(self) -> None:
        """Change the detector in use; its flag filter starts over."""
        old, new = self.active, (self.primary if self.using_fallback else self.fallback)
        old.enabled = False
        new.enabled = self._enabled
        if new.flag_filter is not None:
            new.flag_filter.reset()
        self.active = new

    # ------------------------------------------------------------------ the node's interface

    @property
    def enabled(self) -> bool:
        """Whether the detector in use evaluates (both windows keep filling when off)."""
        return self._enabled

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self._enabled = bool(value)
        self.active.enabled = self._enabled

    def configure(self, **schedule: float | None) -> None:
        """Change both detectors' schedule (:meth:`OnlineDetector.configure`).

        Raises:
            FeatureConfigError: the schedule is not usable (neither is changed: the rule
                does not depend on the bundle).
        """
        self.primary.configure(**schedule)
        self.fallback.configure(**schedule)

    def set_operating(self, threshold: float, min_on_s: float, min_off_s: float) -> None:
        """Set both detectors' operating point (threshold -1: each bundle's own)."""
        self.primary.set_operating(threshold, min_on_s, min_off_s)
        self.fallback.set_operating(threshold, min_on_s, min_off_s)

    def operating_values(self) -> dict[str, str]:
        """Return the operating point of the detector in use (for diagnostics)."""
        return self.active.operating_values()

    def fallback_values(self) -> dict[str, str]:
        """Return which bundle answers and why, and the fallback's counts (diagnostics)."""
        return {'bundle in use': '2D fallback' if self.using_fallback else '3D',
                'bundle in use because': self.watch.reason,
                'windows answered by the 2D fallback': str(self.fallback_windows),
                'depth switches': str(self.watch.switches)}

    @property
    def counts(self) -> DetectorCounts:
        """Return the counts of the stream (a new snapshot on each call).

        Samples as the 2D detector counted them (it takes every sample with a gaze point),
        plus those dropped for want of depth while the 3D one was in use; evaluations
        summed over both.
        """
        two, three = self.fallback.counts, self.primary.counts
        values = {name: getattr(two, name) for name in _SAMPLE_COUNTS}
        values.update({name: getattr(two, name) + getattr(three, name)
                       for name in _WINDOW_COUNTS})
        values['invalid'] += self.no_depth
        return DetectorCounts(**values, no_depth=self.no_depth)

    def counters(self) -> dict[str, int]:
        """All counters by name (a snapshot of :attr:`counts`)."""
        return dataclasses.asdict(self.counts)

    @property
    def gap_ns(self) -> int:
        """The 3D window's reset gap (ns)."""
        return self.primary.gap_ns

    @property
    def heatmap(self) -> SlidingHeatmap:
        """The window of the detector in use."""
        return self.active.heatmap

    @property
    def config(self) -> FeatureConfig:
        """The 3D detector's feature config."""
        return self.primary.config


def usable_mask(xyz: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Return, per sample, whether a :class:`DepthFallback` uses its 3D detector after it.

    The offline twin of the online choice: ``xyz`` (n x 3, scene pixels and metres) runs
    through a :class:`DepthWatch` exactly as :meth:`DepthFallback.push` runs it (only the
    samples with finite x and y); a sample without a gaze point keeps the previous answer.
    """
    arr = np.asarray(xyz, dtype=np.float64)
    out = np.zeros(len(arr), dtype=bool)
    watch = DepthWatch()
    usable = False
    for i, (x, y, z) in enumerate(arr.tolist()):
        if x - x == 0.0 and y - y == 0.0:
            usable = watch.push(z)
        out[i] = usable
    return out


def check_pair(primary: Bundle, fallback: Bundle, path: Path | str) -> None:
    """Check that ``fallback`` (read from ``path``) can answer for the 3D ``primary``.

    Raises:
        BundleError: ``fallback`` is not 2D, or trained at another resolution.
    """
    cfg, other = primary.config, fallback.config
    if other.dims != 2:
        raise BundleError(f'fallback bundle {path} is {other.dims}D: the bundle that answers '
                          'while the gaze has no usable depth must be 2D')
    if (other.width, other.height) != (cfg.width, cfg.height):
        raise BundleError(
            f'fallback bundle {path} was trained at {other.width}x{other.height} px but the 3D '
            f'bundle at {cfg.width}x{cfg.height}: use a 2D bundle of the same camera')


def load_fallback(primary: Bundle, path: Path | str | None,
                  max_bytes: int | None = None) -> Bundle | None:
    """Load and check the 2D bundle at ``path`` for the 3D ``primary`` (None: no fallback).

    A 2D ``primary`` needs none (None). ``max_bytes``: as :func:`load_bundle`.

    Raises:
        BundleError: the file is missing, corrupt or not a 2D bundle of the same camera;
            the message says it is the fallback.
    """
    if path is None or primary.config.dims != 3:
        return None
    try:
        fallback = load_bundle(path, max_bytes=max_bytes or DEFAULT_MAX_BYTES)
    except BundleError as err:
        raise BundleError(f'fallback bundle (answers while the gaze has no usable depth): '
                          f'{err}') from None
    check_pair(primary, fallback, path)
    return fallback
