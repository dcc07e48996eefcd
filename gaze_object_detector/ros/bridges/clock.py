"""Tracker clock -> ROS clock: a minimum-round-trip offset estimate (pure, no DDS).

A bridge asks the tracker for its time ``r`` between two readings of the ROS clock, ``a``
(just before the request) and ``b`` (just after the answer). If the request and the answer
take equally long, the tracker read its clock at the midpoint ``(a + b) / 2``, so

    offset = (a + b) / 2 - r        ros_time = tracker_time + offset

and the error of that offset is at most half the round trip ``(b - a) / 2`` (all of the
round trip on one leg), plus half the tracker clock's resolution. Of one round of repeated
round trips the one with the shortest round trip is kept (it has the smallest error bound
and is the least disturbed by scheduling); the uncertainty reported is that bound. Rounds
are repeated every ``period_s`` so that drift between the clocks stays small; each new
round replaces the estimate (the step is kept for diagnostics).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

#: One round trip: (ROS time before the request ns, tracker time ns, ROS time after ns).
RoundTrip = tuple[int, int, int]


@dataclasses.dataclass(frozen=True)
class ClockEstimate:
    """The offset of one round: ``ros_ns = tracker_ns + offset_ns``."""

    offset_ns: int
    uncertainty_ns: int
    rtt_ns: int
    round_trips: int
    measured_at_ns: int
    step_ns: int = 0

    def to_ros(self, tracker_ns: int) -> int:
        """Map a tracker time (ns) into the ROS clock (ns)."""
        return tracker_ns + self.offset_ns


def best_round_trip(round_trips: Sequence[RoundTrip], resolution_ns: int = 0
                    ) -> ClockEstimate:
    """Estimate the offset from the round trip with the shortest duration.

    Args:
        round_trips: ``(before_ns, tracker_ns, after_ns)`` triples; ``after >= before``.
        resolution_ns: Resolution of the tracker's clock (e.g. 1 ms for the Real-Time
            API's time echo); half of it is added to the uncertainty.

    Raises:
        ValueError: No usable round trip (empty, or every one runs backwards).
    """
    usable = [rt for rt in round_trips if rt[2] >= rt[0]]
    if not usable:
        raise ValueError(f'clock: no usable round trip among {len(round_trips)} '
                         '(need after >= before)')
    before, tracker, after = min(usable, key=lambda rt: rt[2] - rt[0])
    rtt = after - before
    offset = (before + after) // 2 - tracker
    return ClockEstimate(offset_ns=offset, uncertainty_ns=(rtt + resolution_ns + 1) // 2,
                         rtt_ns=rtt, round_trips=len(usable), measured_at_ns=after)


class ClockOffsetEstimator:
    """Keeps the current offset estimate and says when the next round is due.

    Args:
        round_trips: Round trips per round (the shortest one is kept).
        period_s: Seconds of ROS time between rounds.
        resolution_ns: Resolution of the tracker clock (see :func:`best_round_trip`).
    """

    def __init__(self, round_trips: int = 20, period_s: float = 10.0,
                 resolution_ns: int = 0) -> None:
        """Check and store the settings (no estimate yet)."""
        if round_trips < 1:
            raise ValueError(f'clock: round_trips must be >= 1, got {round_trips}')
        if not period_s > 0:
            raise ValueError(f'clock: period_s must be > 0, got {period_s}')
        self.round_trips = int(round_trips)
        self.period_ns = int(period_s * 1e9)
        self.resolution_ns = int(resolution_ns)
        self.estimate: ClockEstimate | None = None
        self.rounds = 0

    def current(self) -> ClockEstimate:
        """Return the current estimate; raise ``ValueError`` before the first round."""
        if self.estimate is None:
            raise ValueError('no clock offset estimate yet (no round measured since the '
                             'connection)')
        return self.estimate

    def due(self, now_ns: int) -> bool:
        """Tell whether it is time for a round: none yet, or the last is ``period_s`` old."""
        est = self.estimate
        return est is None or now_ns - est.measured_at_ns >= self.period_ns

    def measure(self, ros_now: Callable[[], int], tracker_now: Callable[[], int]
                ) -> ClockEstimate:
        """Run one round with the given clocks and adopt its estimate.

        ``tracker_now`` does the request (e.g. Pupil Remote's ``t``) and returns the
        tracker's time in ns; its exceptions propagate (the round is then discarded).
        """
        trips = []
        for _ in range(self.round_trips):
            before = ros_now()
            tracker = tracker_now()
            trips.append((before, tracker, ros_now()))
        return self.adopt(best_round_trip(trips, self.resolution_ns))

    def adopt(self, estimate: ClockEstimate) -> ClockEstimate:
        """Make ``estimate`` the current one (recording the step from the previous one)."""
        prev = self.estimate
        if prev is not None:
            estimate = dataclasses.replace(estimate,
                                           step_ns=estimate.offset_ns - prev.offset_ns)
        self.estimate = estimate
        self.rounds += 1
        return estimate

    def reset(self) -> None:
        """Forget the estimate (after a reconnect the tracker's clock may have changed)."""
        self.estimate = None
