"""The detector's fast path (ros/drain.py) over real DDS, and its fallback to plain rclpy."""

from __future__ import annotations

import os
import time
import types

from gaze_object_detector.ros import drain
from geometry_msgs.msg import PointStamped
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy


def test_queued_messages_are_taken_in_order_without_the_executor() -> None:
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=os.getpid() % 90 + 1)
    try:
        node = rclpy.create_node('drain_test', namespace=f'/drain_{os.getpid()}',
                                 context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        sub = node.create_subscription(PointStamped, 'gaze', lambda msg: None, qos)
        pub = node.create_publisher(PointStamped, 'gaze', qos)
        end = time.monotonic() + 20
        while pub.get_subscription_count() == 0:
            assert time.monotonic() < end, 'not matched'
            time.sleep(0.01)
        queued = drain.QueuedMessages(sub, PointStamped, pytest.fail)
        assert queued.enabled
        for k in range(5):
            msg = PointStamped()
            msg.point.x = float(k)
            pub.publish(msg)
        got: list[float] = []
        while len(got) < 5:   # no executor spins: only the adapter takes
            assert time.monotonic() < end + 20, f'took only {got}'
            msg = queued.take()
            if msg is not None:
                got.append(msg.point.x)
        assert got == [0.0, 1.0, 2.0, 3.0, 4.0] and queued.take() is None
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_changed_internals_fall_back_to_plain_rclpy_once(monkeypatch) -> None:
    reasons: list[str] = []
    queued = drain.QueuedMessages(types.SimpleNamespace(), PointStamped,  # no .handle
                                  reasons.append)
    assert queued.take() is None and queued.take() is None
    assert not queued.enabled and len(reasons) == 1 and 'AttributeError' in reasons[0]
    monkeypatch.setenv(drain.FAST_PATHS_ENV, '')
    assert not drain.QueuedMessages(None, PointStamped, reasons.append).enabled
    monkeypatch.delenv(drain.FAST_PATHS_ENV)
    assert drain.QueuedMessages(None, PointStamped, reasons.append).enabled
