"""The detector node's /diagnostics status: rates, drops, latency and the model.

Kept out of the node so the node holds only parameters, QoS, pub/sub and services; the
numbers come from the node's message counters (:class:`NodeStats`) and the online
detector's window counters (:class:`~gaze_object_detector.core.detection.DetectorCounts`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaze_object_detector.core.detection import DetectorCounts
from gaze_object_detector.ros.conversions import Time


@dataclasses.dataclass
class NodeStats:
    """Message-level counters of the node since start (the window's are on ``online``)."""

    received: int = 0
    malformed: int = 0
    lost: int = 0
    unstamped: int = 0
    latency_sum_s: float = 0.0
    latency_max_s: float = 0.0


class Timeline:
    """Samples missing from the gaze timeline, judged against the tracker's nominal rate.

    A tracker's samples need not be evenly spaced: Pupil Invisible's 200 Hz gaze comes 4, 4,
    4 and 8 ms apart. So a step is not a gap by itself: the time the steps run ahead of the
    nominal period is accumulated (and what they run behind is credited, up to two periods);
    a lead of 3/4 period or more is missing samples (rounded, from 3/4 up). Steps backwards
    or beyond the reset gap start over (the window resets there).
    """

    def __init__(self, rate_hz: float) -> None:
        """Start empty at the tracker's nominal ``rate_hz``."""
        self.rate_hz = rate_hz
        self.missing = 0
        self._last: int | None = None
        self._lead = 0.0

    def add(self, t_ns: int, gap_ns: int) -> None:
        """Take one sample stamp (ns); ``gap_ns`` is the window's reset gap."""
        last, self._last = self._last, t_ns
        if last is None:
            return
        step = t_ns - last
        if step <= 0 or step > gap_ns:
            self._lead = 0.0
            return
        period = 1e9 / self.rate_hz
        lead = max(self._lead + step - period, -2.0 * period)
        if lead >= 0.75 * period:
            whole = int(lead / period + 0.25)
            self.missing += whole
            lead -= whole * period
        self._lead = lead


class DetectorDiagnostics:
    """One :class:`DiagnosticStatus` per period from the counters' change since the last."""

    def __init__(self, name: str, stats: NodeStats, counts: DetectorCounts,
                 now: float = 0.0) -> None:
        """Start the first period at ``now`` (monotonic seconds) with these counters."""
        self.name = name
        self._last = (now or time.monotonic(), dataclasses.replace(stats),
                      dataclasses.replace(counts))

    def status(self, now: float, s: NodeStats, c: DetectorCounts, info: dict[str, Any], *,
               enabled: bool, expected_rate_hz: float, lost_reported: bool,
               last_input: float | None, hardware_id: str, missing: int) -> DiagnosticStatus:
        """Return the status of the period ending ``now``; resets the period's maximum."""
        then, before, counts_before = self._last
        span = max(now - then, 1e-9)
        n_eval = c.evaluations - counts_before.evaluations
        mean_ms = 1e3 * (s.latency_sum_s - before.latency_sum_s) / n_eval if n_eval else 0.0
        rate = (s.received - before.received) / span
        bad = (c.invalid - counts_before.invalid) + (s.malformed - before.malformed)
        level, message = DiagnosticStatus.OK, (f'{rate:.1f} Hz gaze, {n_eval / span:.1f} '
                                               'evaluations/s')
        silent = None if last_input is None else now - last_input
        if silent is None or silent > 2.0:
            level = DiagnosticStatus.WARN
            message = 'no gaze received yet' if silent is None else \
                f'no gaze received for {silent:.1f} s'
        elif bad > 0.5 * max(s.received - before.received, 1):
            level, message = DiagnosticStatus.WARN, f'{bad} of the last samples were invalid'
        elif span >= 0.5 and rate < 0.5 * expected_rate_hz:
            level = DiagnosticStatus.WARN
            message = (f'{rate:.1f} Hz gaze, below half the expected {expected_rate_hz:g} Hz '
                       '(expected_rate_hz): samples are lost or the tracker is slow')
        if not enabled:
            message += ' (disabled)'
        values = {
            'input rate (Hz)': f'{rate:.2f}',
            'samples received': s.received,
            'invalid samples dropped (NaN/inf)': c.invalid,
            'of them without depth (3D model)': c.no_depth,
            'out-of-order samples dropped': c.out_of_order,
            'malformed messages dropped': s.malformed,
            'expected input rate (Hz)': f'{expected_rate_hz:g}',
            'samples missing (gaps in stamps)': missing,
            'messages lost (transport event)': (s.lost if lost_reported
                                                else 'not reported by this RMW'),
            'unstamped samples (stamp 0)': s.unstamped,
            'out-of-image samples clamped': c.clamped,
            'window resets': c.resets,
            'evaluations': c.evaluations,
            'detections': c.detections,
            'non-finite boxes dropped': c.bad_boxes,
            'evaluation latency mean, last period (ms)': f'{mean_ms:.3f}',
            'evaluation latency max, last period (ms)': f'{1e3 * s.latency_max_s:.3f}',
            **info,
        }
        status = DiagnosticStatus(level=level, name=self.name, message=message,
                                  hardware_id=hardware_id)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        s.latency_max_s = 0.0
        self._last = (now, dataclasses.replace(s), dataclasses.replace(c))
        return status

    @staticmethod
    def array(status: DiagnosticStatus, stamp: Time) -> DiagnosticArray:
        """Wrap ``status`` in a DiagnosticArray stamped ``stamp``."""
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp
        return array
