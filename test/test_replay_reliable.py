"""Replay never loses a reliable message silently; long gaps are skipped with a warning.

Real rclpy publishers and subscribers over loopback DDS (a private context and domain id
each), real bag files. No assertion on wall-clock time: the tests count messages and waits.
"""

import os
import subprocess
import sys

from gaze_object_detector.bags import format as bag
from gaze_object_detector.ros import bag_player, replay_pacing
import numpy as np
import pytest
from rosbags.rosbag2 import Writer
import test_bag
from test_bag import Listener, make_recording, stamp

publisher_node = test_bag.publisher_node   # the same fixture, on test_bag's domain id
DOMAIN_ID = test_bag.DOMAIN_ID


_SUBSCRIBER = """
import sys, time
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('paused_subscriber')
got = []
node.create_subscription(PointStamped, '/gaze', lambda m: got.append(
    m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
    QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
print('ready', flush=True)
deadline = time.monotonic() + 120
while len(got) < int(sys.argv[1]) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print(' '.join(map(str, got)), flush=True)
"""


def test_a_subscriber_stalled_for_a_second_still_gets_every_message(tmp_path,
                                                                    publisher_node):
    """The subscriber's process is stopped (SIGSTOP) for 1 s mid-stream, then resumed.

    It does not acknowledge while stopped; a history of the recorded 100 messages then
    overwrote what it had not received (about a third of the stream was lost). Paced on
    acknowledgements, every message arrives, in order.
    """
    import signal
    import threading

    rec = make_recording(n=3000)
    path = bag.write_bag(rec, tmp_path)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    child = subprocess.Popen([sys.executable, '-c', _SUBSCRIBER, '3000'], env=env,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'

        def pause(topic, t, raw, wall, count=[0]):
            count[0] += 1
            if count[0] == 1000:
                os.kill(child.pid, signal.SIGSTOP)
                threading.Timer(1.0, os.kill, (child.pid, signal.SIGCONT)).start()
        with bag_player.BagPlayer(path, publisher_node, topics=['/gaze'], rate=5.0) as player:
            assert player.wait_for_subscribers(1, 30.0)
            stats = player.play(on_publish=pause)
            assert player.wait_for_acks(30.0)
        out, _ = child.communicate(timeout=120)
    finally:
        os.kill(child.pid, signal.SIGCONT) if child.poll() is None else None
        child.kill()
    got = [int(v) for v in out.split()]
    assert stats.per_topic['/gaze'] == 3000
    assert len(got) == 3000 and got == rec.gaze_t.tolist()


def test_a_full_history_waits_for_acknowledgements(tmp_path, publisher_node):
    """Looping past the history depth: the player waits, and every message still arrives."""
    rec = make_recording(n=1500)
    path = bag.write_bag(rec, tmp_path)
    listener = Listener(DOMAIN_ID)
    published = []
    try:
        with bag_player.BagPlayer(path, publisher_node, topics=['/gaze'], rate=200.0,
                                  depth=1000) as player:
            assert player.wait_for_subscribers(1, 10.0)
            assert listener.wait_matched(['/gaze'])
            stats = player.play(loop=True, on_publish=lambda *a: published.append(a[1]),
                                should_stop=lambda: len(published) >= 4500)
            assert player.wait_for_acks(30.0)
        assert stats.messages == 4500 and stats.loops == 2
        assert listener.wait_for({'/gaze': 4500}, timeout=60.0), len(listener.got['/gaze'])
        assert [stamp(m) for m in listener.got['/gaze']] == rec.gaze_t.tolist() * 3
        assert stats.pacing.ack_waits >= 4   # before messages 1001, 2001, 3001 and 4001
        assert stats.pacing.ack_timeouts == 0
    finally:
        listener.close()


def test_best_effort_is_not_paced(tmp_path, publisher_node):
    from rclpy.qos import qos_profile_sensor_data

    path = bag.write_bag(make_recording(n=500), tmp_path)
    with bag_player.BagPlayer(path, publisher_node, rate=200.0, depth=10,
                              qos=qos_profile_sensor_data) as player:
        stats = player.play()
    assert stats.messages > 500 and stats.pacing.ack_waits == 0


def test_the_slow_down_is_one_line_saying_by_how_much():
    pacing = replay_pacing.Pacing(scheduled_s=2.0, taken_s=5.0, messages=8000,
                                  ack_wait_s=3.0, ack_waits=3)
    assert replay_pacing.pacing_line(pacing, 20.0) == (
        'replay: paced to 1600 msg/s, 2.5 x slower than --rate 20 asked (waited 3.0 s in '
        '3 wait(s) for reliable subscribers to acknowledge)')
    pacing.ack_wait_s = 0.0
    assert 'publishing could not go faster' in replay_pacing.pacing_line(pacing, 20.0)
    assert replay_pacing.pacing_line(replay_pacing.Pacing(2.0, 2.05, 100), 1.0) is None


def _bag_with_times(folder, times):
    """Write a /gaze bag with rosbags directly, its messages at the given bag times."""
    store = bag.typestore()
    types = store.types
    msg = types[bag.POINT_STAMPED](types['std_msgs/msg/Header'](
        types['builtin_interfaces/msg/Time'](1, 0), 'scene_camera'),
        types['geometry_msgs/msg/Point'](1.0, 2.0, 3.0))
    raw = store.serialize_cdr(msg, bag.POINT_STAMPED)
    with Writer(folder, version=9) as writer:
        conn = writer.add_connection('/gaze', bag.POINT_STAMPED, typestore=store)
        for t in times:
            writer.write(conn, t, raw)
    return folder


def _replay(path, *args, timeout=90):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.run(
        [sys.executable, '-c', 'from gaze_object_detector.cli.ros import replay_main; '
         'replay_main()', str(path), '--wait-for', '0', '--quiet', *args],
        env=env, capture_output=True, text=True, timeout=timeout)


def test_a_message_stamped_int64_max_is_a_skipped_gap_not_a_sleep_for_centuries(tmp_path):
    path = _bag_with_times(tmp_path / 'far', [10**18, 10**18 + 10**6, 2**63 - 1])
    done = _replay(path)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith('warning:')]
    assert len(warnings) == 1 and 'longer than --max-gap 60 s: skipped' in warnings[0]
    assert f'message at {2**63 - 1} ns' in warnings[0]
    assert 'replay: 3 message(s) published: /gaze 3' in done.stdout
    done = _replay(path, '--clock')
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1 and err[-1].startswith('error: ') and 'cannot go on /clock' \
        in err[-1] and 'Traceback' not in done.stderr
    done = _replay(path, '--max-gap', '0')
    assert done.returncode == 2 and "'0' is outside" in done.stderr


def test_gaps_within_the_maximum_are_waited_for(publisher_node, tmp_path):
    times = (10**18 + np.array([0, 1, 2, 150]) * 10**6).tolist()   # 0.148 s gap
    path = _bag_with_times(tmp_path / 'near', times)
    with bag_player.BagPlayer(path, publisher_node, rate=1.0, max_gap_s=0.1) as player:
        skipped = player.play()
    with bag_player.BagPlayer(path, publisher_node, rate=1.0, max_gap_s=0.2) as player:
        waited = player.play()
    assert (skipped.pacing.gaps_skipped, waited.pacing.gaps_skipped) == (1, 0)
    assert skipped.pacing.gap_skipped_s == pytest.approx(0.148)
