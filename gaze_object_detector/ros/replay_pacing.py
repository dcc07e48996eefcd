"""How replay paces itself: the recorded timing, long gaps, and reliable acknowledgements.

:class:`Schedule` says when each message is due (``start + (t - t_first) / rate`` on a
monotonic clock, so timing does not drift); a gap of more than ``max_gap_s`` of bag time
between two messages is not waited for (a warning names it). :class:`AckGate` makes a
reliable publisher wait until its subscribers acknowledged what it sent before it sends more
than its history depth, so the history never overwrites a message a reliable
subscriber has not received: reliable means reliable, at the cost of slowing down when a
subscriber acknowledges slowly. A wait pauses the schedule (no burst to catch up
afterwards, which a subscriber's own queue could not hold). Reliable publishers get a
history of :data:`RELIABLE_WINDOW` messages (or the recorded depth when deeper), so a
subscriber that keeps up is rarely waited for. :func:`pacing_line` says by how much replay
slowed down.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
import math
import time
from typing import Any

#: Gaps longer than this (seconds of bag time) are skipped, with a warning (``--max-gap``).
DEFAULT_MAX_GAP_S = 60.0
#: ``--max-gap`` range (a day of bag time at most).
MIN_MAX_GAP_S, MAX_MAX_GAP_S = 1e-3, 86400.0
#: History depth of a reliable publisher (at least; at most the topic's message count).
RELIABLE_WINDOW = 100_000
#: How long one wait for acknowledgements may take before replay goes on with a warning.
DEFAULT_ACK_TIMEOUT_S = 10.0
#: A wait for acknowledgements is cut into slices this long (Ctrl-C stays responsive).
_ACK_SLICE_NS = 100_000_000
#: A replay that took this much longer than the rate asked reports it.
_SLOWER = 1.05
#: Shorter schedules (s) are not judged: their wall time is mostly start-up noise.
_MIN_JUDGED_S = 0.2
#: Warnings printed for skipped gaps (the rest are counted).
_GAP_WARNINGS = 3


def sleep_until(due_ns: int) -> None:
    """Sleep until ``time.perf_counter_ns()`` reaches ``due_ns`` (small wake-up overshoot)."""
    while True:
        remaining = due_ns - time.perf_counter_ns()
        if remaining <= 0:
            return
        # Sleep most of the way, then re-check: wake-up overshoot stays small.
        time.sleep(remaining / 1e9 if remaining > 2_000_000 else remaining / 2e9)


@dataclasses.dataclass
class Pacing:
    """What pacing did over a replay (all loops)."""

    scheduled_s: float = 0.0   # wall time the rate asked for (skipped gaps excluded)
    taken_s: float = 0.0       # wall time publishing took
    messages: int = 0          # messages in the judged schedules
    ack_wait_s: float = 0.0
    ack_waits: int = 0
    ack_timeouts: int = 0
    gaps_skipped: int = 0
    gap_skipped_s: float = 0.0


class Schedule:
    """When each message is due; one :meth:`begin` per pass through the bag."""

    def __init__(self, rate: float, max_gap_s: float, pacing: Pacing,
                 warn: Callable[[str], None]) -> None:
        """``rate`` inf: nothing is waited for (and no gap is judged)."""
        self.rate = rate
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.pacing = pacing
        self.warn = warn
        self._origin = self._began = self._t0 = self._prev = self._skipped = self._count = 0

    def pause(self, wall_ns: int) -> None:
        """Push every later due time back by ``wall_ns`` (a wait for acknowledgements)."""
        self._origin += wall_ns

    def begin(self, t0_ns: int) -> None:
        """Start a pass whose bag time starts at ``t0_ns``, now."""
        self._origin = self._began = time.perf_counter_ns()
        self._t0 = self._prev = t0_ns
        self._skipped = self._count = 0

    def wait(self, t_ns: int) -> None:
        """Sleep until the message of bag time ``t_ns`` is due (skip a too long gap)."""
        if not math.isfinite(self.rate):
            return
        gap = t_ns - self._prev
        if gap > self.max_gap_ns:
            self._skipped += gap
            self.pacing.gaps_skipped += 1
            self.pacing.gap_skipped_s += gap / 1e9
            if self.pacing.gaps_skipped <= _GAP_WARNINGS:
                self.warn(f'warning: replay: a gap of {gap / 1e9:.6g} s of bag time before '
                          f'the message at {t_ns} ns is longer than --max-gap '
                          f'{self.max_gap_ns / 1e9:g} s: skipped (published at once)')
        self._prev = t_ns
        self._count += 1
        sleep_until(self._origin + int((t_ns - self._t0 - self._skipped) / self.rate))

    def end(self) -> None:
        """End a pass: add its asked-for and its taken wall time to the pacing figures."""
        if not math.isfinite(self.rate) or self._count == 0:
            return
        scheduled = (self._prev - self._t0 - self._skipped) / self.rate / 1e9
        if scheduled >= _MIN_JUDGED_S:
            self.pacing.scheduled_s += scheduled
            self.pacing.taken_s += (time.perf_counter_ns() - self._began) / 1e9
            self.pacing.messages += self._count


def _is_reliable(publisher: Any) -> bool:
    from rclpy.qos import ReliabilityPolicy

    return bool(publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE)


class AckGate:
    """Hold reliable publishers to at most their history depth unacknowledged.

    Before a reliable publisher sends message ``depth + 1`` since its subscribers last
    acknowledged everything, it waits until they have: its KEEP_LAST history cannot
    overwrite a message they have not received. A KEEP_ALL history is held to
    :data:`RELIABLE_WINDOW` (it would grow without bound).

    Args:
        publishers: topic -> rclpy publisher; best-effort ones are left alone.
        timeout_s: Longest wait for one batch's acknowledgements; then replay goes on with
            a warning (a stalled subscriber must not stop it for ever).
        schedule: Paused by each wait.
        warn: Prints a warning line.
        should_stop: Ends a wait early (Ctrl-C, a stop request).
    """

    def __init__(self, publishers: dict[str, Any], timeout_s: float, schedule: Schedule,
                 warn: Callable[[str], None],
                 should_stop: Callable[[], bool] | None = None) -> None:
        """Find the reliable publishers and their batch sizes."""
        from rclpy.qos import HistoryPolicy

        self.publishers = {t: p for t, p in publishers.items() if _is_reliable(p)}
        self.batch = {t: max(1, p.qos_profile.depth)
                      if p.qos_profile.history == HistoryPolicy.KEEP_LAST else RELIABLE_WINDOW
                      for t, p in self.publishers.items()}
        self.pending = dict.fromkeys(self.publishers, 0)
        self.timeout_ns = int(timeout_s * 1e9)
        self.schedule = schedule
        self.pacing = schedule.pacing
        self.warn = warn
        self.should_stop = should_stop

    def admit(self, topic: str) -> None:
        """Call before sending on ``topic``: wait first if its history is all unacknowledged."""
        pending = self.pending.get(topic)
        if pending is None:
            return
        if pending >= self.batch[topic]:
            self._wait(topic)
        self.pending[topic] += 1

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait for the acknowledgements of everything sent; False if one timed out."""
        results = [self._wait(topic, timeout_s, count=False) for topic in self.publishers]
        return all(results)

    def _wait(self, topic: str, timeout_s: float | None = None, count: bool = True) -> bool:
        from rclpy.duration import Duration

        self.pending[topic] = 0
        start = time.perf_counter_ns()
        deadline = start + (self.timeout_ns if timeout_s is None else int(timeout_s * 1e9))
        publisher = self.publishers[topic]
        acked = publisher.wait_for_all_acked(Duration(nanoseconds=0))
        while not acked and time.perf_counter_ns() < deadline:
            if self.should_stop is not None and self.should_stop():
                break
            slice_ns = min(_ACK_SLICE_NS, max(deadline - time.perf_counter_ns(), 1))
            acked = publisher.wait_for_all_acked(Duration(nanoseconds=slice_ns))
        waited_ns = time.perf_counter_ns() - start
        waited = waited_ns / 1e9
        if count:
            self.schedule.pause(waited_ns)
            self.pacing.ack_wait_s += waited
            self.pacing.ack_waits += 1
        if not acked and not (self.should_stop is not None and self.should_stop()):
            self.pacing.ack_timeouts += 1
            if self.pacing.ack_timeouts == 1:
                self.warn(f'warning: replay: a reliable subscriber of {topic} did not '
                          f'acknowledge within {waited:.3g} s; going on, so it may miss '
                          'messages (it is stalled or too slow)')
        return acked


def pacing_line(pacing: Pacing, rate: float) -> str | None:
    """One line when replay ran slower than ``rate`` asked (why, by how much), else None."""
    if pacing.scheduled_s <= 0 or pacing.taken_s <= pacing.scheduled_s * _SLOWER:
        return None
    factor = pacing.taken_s / pacing.scheduled_s
    per_s = pacing.messages / pacing.taken_s
    why = (f'waited {pacing.ack_wait_s:.1f} s in {pacing.ack_waits} wait(s) for reliable '
           'subscribers to acknowledge' if pacing.ack_wait_s > 0.02 * pacing.taken_s else
           'publishing could not go faster')
    return (f'replay: paced to {per_s:.0f} msg/s, {factor:.1f} x slower than --rate '
            f'{rate:g} asked ({why})')
