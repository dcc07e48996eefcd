"""The detector's one fast path: taking the gaze queued behind the message the executor gave.

rclpy's executor hands a subscription one message per wake-up (wait set, take, task); when
gaze arrives faster than that round trip, the subscription's queue fills and, with
sensor-data QoS, overflows. :class:`QueuedMessages` lets the callback take what else is
queued (up to :data:`DRAIN_MAX`) straight from the subscription, as the executor itself
does. What it pays for is measured in docs/node.md ("Fast paths"): at the demo's 10x replay
(2,000 Hz) every gaze sample reaches the node with it, a quarter are lost without it.

It is the one place that reaches into rclpy's internals (``Subscription.handle.take_message``,
what ``rclpy.executors`` calls): where they are missing or changed, the first call logs why
and falls back to the plain path for good (every message through the executor), and
``GAZE_OBJECT_DETECTOR_FAST_PATHS=`` (set, empty) turns it off.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from typing import Any

#: Fast paths on (comma-separated); unset: all of them (``drain``), empty: plain rclpy.
FAST_PATHS_ENV = 'GAZE_OBJECT_DETECTOR_FAST_PATHS'
#: Messages taken per executor wake-up at most (timers and services stay served in a flood).
DRAIN_MAX = 64


class QueuedMessages:
    """Take a subscription's queued messages past the executor, or fall back to it."""

    def __init__(self, subscription: Any, msg_type: Any,
                 on_fallback: Callable[[str], None]) -> None:
        """Use ``subscription`` (of ``msg_type``); ``on_fallback(reason)`` is called once."""
        self.enabled = 'drain' in os.environ.get(FAST_PATHS_ENV, 'drain').split(',')
        self._subscription, self._type = subscription, msg_type
        self._on_fallback = on_fallback

    def take(self) -> Any | None:
        """Return the next queued message; None when none is queued or the path is off."""
        if not self.enabled:
            return None
        try:
            handle = self._subscription.handle
            with handle:
                taken = handle.take_message(self._type, False)
        except (AttributeError, TypeError) as err:   # rclpy's internals changed
            self.enabled = False
            self._on_fallback(f'{type(err).__name__}: {err}')
            return None
        return None if taken is None else taken[0]
