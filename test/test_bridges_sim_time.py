"""A bridge with ``use_sim_time`` and no ``/clock`` warns and waits (real DDS, fake tracker).

Before the first ``/clock`` message the ROS clock reads 0, so gaze would be stamped near
0 s. The Pupil Core bridge, against the loopback fake Pupil Remote of ``test_bridges.py``,
must report that it waits, publish nothing, and stream once a clock arrives, stamped on it.
"""

from __future__ import annotations

import pytest

pytest.importorskip('zmq')
pytest.importorskip('msgpack')
from rcl_interfaces.msg import Log  # noqa: E402, I100, I202
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from test_bridges import FakePupil, gaze_datum, Harness, wait_until, warm_up  # noqa: E402

NS = 1_000_000_000


def test_use_sim_time_without_clock_warns_and_waits() -> None:
    fake = FakePupil(offset_ns=0)
    h = Harness(fake.port, use_sim_time=True)
    try:
        wait_until(lambda: any(d['connection'] == 'waiting for /clock'
                               for d in h.diagnostics), what='the waiting state')
        assert 'SUB_PORT' not in fake.requests   # it has not connected to the tracker
        logs: list[Log] = []
        h.io.create_subscription(Log, '/rosout', logs.append, QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        wait_until(lambda: any('no /clock' in log.msg for log in logs), what='the warning')
        warning = next(log for log in logs if 'no /clock' in log.msg)
        assert warning.level == Log.WARN and 'use_sim_time' in warning.msg
        for seq in range(20):   # the tracker streams; nothing may be stamped near 0 s
            fake.send('gaze.3d.01.', gaze_datum(seq, fake.pupil_time(), 'gaze.3d.01.',
                                                1.0, 900))
        assert h.got == []
        clock_pub = h.io.create_publisher(Clock, '/clock', 10)
        msg = Clock()
        msg.clock.sec = 5000
        clock_pub.publish(msg)
        wait_until(lambda: h.bridge.ros_now_ns() > 0, what='the /clock time')
        warm_up(fake, h)
        got = h.got[-1].header.stamp
        assert abs(got.sec + got.nanosec / NS - 5000) < 60, got
    finally:
        h.close()
        fake.close()
