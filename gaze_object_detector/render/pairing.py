"""Pairing scene frames with gaze and detections by stamp, never by arrival order (pure).

Every input carries the time it is about: a frame its exposure, a gaze sample its
measurement, a detection the newest gaze sample of its window. A frame stamped ``f`` shows
the gaze samples stamped in ``(f - trail_s, f]`` (the newest of them is the current gaze
point, none when it is invalid) and the newest detection stamped ``<= f`` that is at most
``detection_max_age_s`` older than the frame. Streams arrive late and in any order relative
to each other, so a frame waits until the gaze stream (and, when it is stamped for every
evaluation, the detection stream) has passed its stamp, or until it has waited
``max_wait_s`` of wall time; then it is drawn with what has arrived.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

from gaze_object_detector.core.detector import NS_PER_S
from gaze_object_detector.render.overlay import Box, OverlayContent
import numpy as np


class _Series:
    """Time-sorted values; late arrivals are inserted in stamp order."""

    def __init__(self) -> None:
        self.t: list[int] = []
        self.values: list[Any] = []

    def add(self, t_ns: int, value: Any) -> None:
        if not self.t or t_ns > self.t[-1]:
            self.t.append(t_ns)
            self.values.append(value)
            return
        i = bisect.bisect_right(self.t, t_ns)
        if i and self.t[i - 1] == t_ns:
            self.values[i - 1] = value   # the same stamp again: the newer message wins
            return
        self.t.insert(i, t_ns)
        self.values.insert(i, value)

    def newest(self) -> int | None:
        return self.t[-1] if self.t else None

    def forget_before(self, t_ns: int) -> None:
        i = bisect.bisect_left(self.t, t_ns)
        if i > len(self.t) // 2:   # amortised: cut in halves, not per sample
            del self.t[:i], self.values[:i]


class OverlayPairing:
    """Collects gaze, detections and frames; hands out frames with their paired content.

    Args:
        trail_s: Seconds of gaze drawn as the trail.
        max_wait_s: Wall seconds a frame waits for the other streams to pass its stamp.
        detection_max_age_s: A detection older than this (relative to the frame) is not
            shown.
        wait_for_detections: Also wait for the detection stream to pass the frame's stamp
            (right for ``detections``, stamped at every evaluation; not for the legacy
            box topic, which is published only when an object is detected).
        max_frames: Frames held at most (the oldest are dropped beyond that).
    """

    def __init__(self, trail_s: float = 0.5, max_wait_s: float = 0.3,
                 detection_max_age_s: float = 0.5, wait_for_detections: bool = True,
                 max_frames: int = 30) -> None:
        """Store the settings; nothing received yet."""
        self.trail_ns = int(trail_s * NS_PER_S)
        self.max_wait_s = float(max_wait_s)
        self.max_age_ns = int(detection_max_age_s * NS_PER_S)
        self.wait_for_detections = wait_for_detections
        self.max_frames = int(max_frames)
        self.gaze = _Series()
        self.detections = _Series()
        self._frames: list[tuple[int, float, Any]] = []
        self.dropped_frames = 0

    def add_gaze(self, t_ns: int, x: float, y: float) -> None:
        """Add a gaze sample (NaN x or y: invalid, e.g. a blink)."""
        self.gaze.add(t_ns, (x, y))

    def add_detection(self, t_ns: int, detected: bool, score: float, box: Box | None) -> None:
        """Add the detector's output stamped ``t_ns``."""
        self.detections.add(t_ns, (bool(detected), float(score), box))

    def add_frame(self, t_ns: int, frame: Any, wall_s: float) -> None:
        """Hold a frame (any object, e.g. an RGB array) until its content is complete."""
        bisect.insort(self._frames, (t_ns, wall_s, frame), key=lambda f: (f[0], f[1]))
        while len(self._frames) > self.max_frames:
            self._frames.pop(0)
            self.dropped_frames += 1

    @property
    def pending(self) -> int:
        """Return how many frames are held, not yet handed out."""
        return len(self._frames)

    def _complete(self, t_ns: int) -> bool:
        gaze = self.gaze.newest()
        if gaze is None or gaze < t_ns:
            return False
        if not self.wait_for_detections:
            return True
        det = self.detections.newest()
        return det is not None and det >= t_ns

    def ready(self, wall_s: float, flush: bool = False) -> list[tuple[int, Any, OverlayContent]]:
        """Hand out the frames whose content is complete (or that waited long enough).

        Returns:
            ``(stamp ns, frame, content)`` in stamp order.
        """
        out = []
        while self._frames:
            t_ns, arrived, frame = self._frames[0]
            if not (flush or self._complete(t_ns) or wall_s - arrived >= self.max_wait_s):
                break
            self._frames.pop(0)
            out.append((t_ns, frame, self.content_at(t_ns)))
        if out:
            oldest = out[-1][0] - max(self.trail_ns, self.max_age_ns) - NS_PER_S
            self.gaze.forget_before(oldest)
            self.detections.forget_before(oldest)
        return out

    def content_at(self, t_ns: int) -> OverlayContent:
        """Return what the frame stamped ``t_ns`` shows (from what has arrived so far)."""
        g = self.gaze
        lo = bisect.bisect_right(g.t, t_ns - self.trail_ns)
        hi = bisect.bisect_right(g.t, t_ns)
        trail = np.asarray(g.values[lo:hi], np.float64).reshape(-1, 2)
        point = None
        if len(trail) and math.isfinite(trail[-1, 0]) and math.isfinite(trail[-1, 1]):
            point = (float(trail[-1, 0]), float(trail[-1, 1]))
        d = self.detections
        i = bisect.bisect_right(d.t, t_ns) - 1
        if i < 0 or t_ns - d.t[i] > self.max_age_ns:
            return OverlayContent(trail, point, None, None)
        detected, score, box = d.values[i]
        return OverlayContent(trail, point, box if detected else None, detected, score)
