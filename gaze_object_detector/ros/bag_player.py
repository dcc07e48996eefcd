"""Replay bags with rclpy: :class:`BagPlayer` and the ``replay`` command's :func:`replay`.

Reads with rosbags (:func:`~gaze_object_detector.bags.format.open_reader`) and publishes the
raw CDR bytes with rclpy (no rosbag2 needed), on the recorded QoS, scheduled against a
monotonic start time so timing does not drift; optionally ``/clock`` for ``use_sim_time``.
Respects the user's ROS environment (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``).
Reliable topics are paced on their subscribers' acknowledgements and long gaps are skipped
(:mod:`gaze_object_detector.ros.replay_pacing`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import dataclasses
import itertools
import math
from pathlib import Path
import sys
import time
from typing import Any, TYPE_CHECKING

from gaze_object_detector.bags import files as bag_files, format as bag_format
from gaze_object_detector.core.errors import BagError
from gaze_object_detector.ros import replay_pacing
from gaze_object_detector.ros.replay_pacing import sleep_until  # noqa: F401 - public here
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher

#: Replay speed factors: ``math.inf`` (as fast as possible) or a finite one in this range.
MIN_RATE, MAX_RATE = 1e-3, 1e6
#: The longest ``start_s`` (what a builtin_interfaces/Time can hold).
MAX_START_S = float(2**31)


@dataclasses.dataclass
class ReplayStats:
    """What a replay published."""

    messages: int = 0
    per_topic: dict[str, int] = dataclasses.field(default_factory=dict)
    clock_messages: int = 0
    bag_span_s: float = 0.0
    wall_s: float = 0.0
    loops: int = 0
    interrupted: bool = False
    pacing: replay_pacing.Pacing = dataclasses.field(default_factory=replay_pacing.Pacing)

    @property
    def speed(self) -> float:
        """Bag time replayed per wall-clock second (how many times real time)."""
        return self.bag_span_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> str:
        """One line: how many messages went out per topic."""
        topics = ', '.join(f'{topic} {n}' for topic, n in self.per_topic.items())
        clock = f', /clock {self.clock_messages}' if self.clock_messages else ''
        return f'replay: {self.messages} message(s) published: {topics}{clock}'

    def pacing_line(self, rate: float) -> str | None:
        """One line when replay ran slower than ``rate`` asked (why, by how much), else None."""
        return replay_pacing.pacing_line(self.pacing, rate)


def _message_class(msgtype: str, path: Path) -> type:
    import importlib

    pkg, _, name = msgtype.rpartition('/')
    module = pkg.replace('/', '.')
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise BagError(f'{path}: message type {msgtype!r} is not installed for rclpy '
                       f'(cannot import {module}.{name})') from err


def _rclpy_qos(offers: Sequence[Qos], depth: int | None = None, window: int = 0) -> Any:
    """Return a publisher QoS that serves every recorded offer (as rosbag2 play does).

    ``depth`` None: the recorded depth, for a reliable topic at least ``window``.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(q.reliability != QosReliability.BEST_EFFORT for q in offers)
    latched = bool(offers) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    if depth is None:
        depth = max([q.depth for q in offers if q.history == QosHistory.KEEP_LAST] + [10])
        if reliable:
            depth = max(depth, window)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class BagPlayer:
    """Publish a bag's messages with their recorded timing on an rclpy node.

    Args:
        bag: Bag folder.
        node: The rclpy node that owns the publishers.
        topics: Only these topics (default: all).
        rate: Speed factor (``math.inf``: as fast as possible, no sleeping).
        start_s: Skip the first seconds of the bag.
        clock: Publish ``/clock`` (rosgraph_msgs/Clock) with each message's bag time.
        qos: An rclpy ``QoSProfile`` for every topic instead of the recorded QoS.
        depth: History depth of every publisher instead of the recorded one (default: the
            recorded one, for a reliable topic at least its message count up to
            :data:`~gaze_object_detector.ros.replay_pacing.RELIABLE_WINDOW`; with ``rate``
            inf the largest topic's message count). Reliable publishers wait for
            acknowledgements before more than that is unacknowledged.
        max_gap_s: A gap of more bag time than this between two messages is not waited
            for (a warning names it).
        ack_timeout_s: Longest wait for reliable subscribers to acknowledge a batch (then
            replay goes on, with a warning).

    Raises:
        BagError: not a bag, unknown topics, message types rclpy cannot import.
    """

    def __init__(self, bag: Path | str, node: Node, topics: Sequence[str] | None = None,
                 rate: float = 1.0, start_s: float = 0.0, clock: bool = False,
                 qos: Any = None, depth: int | None = None,
                 max_gap_s: float = replay_pacing.DEFAULT_MAX_GAP_S,
                 ack_timeout_s: float = replay_pacing.DEFAULT_ACK_TIMEOUT_S) -> None:
        """Open the bag and create one publisher per topic."""
        if not (rate == math.inf or MIN_RATE <= rate <= MAX_RATE):
            raise BagError(f'replay rate must be > 0, in [{MIN_RATE:g}, {MAX_RATE:g}] (or 0 '
                           f'on the command line: as fast as possible), got {rate!r}')
        if not 0 <= start_s <= MAX_START_S:
            raise BagError(f'replay start must be in [0, {MAX_START_S:g}] s, got {start_s!r}')
        low, high = replay_pacing.MIN_MAX_GAP_S, replay_pacing.MAX_MAX_GAP_S
        if not low <= max_gap_s <= high:
            raise BagError(f'replay max gap must be in [{low:g}, {high:g}] s, got {max_gap_s!r}')
        if not 0 <= ack_timeout_s <= high:
            raise BagError(f'replay acknowledgement timeout must be in [0, {high:g}] s, got '
                           f'{ack_timeout_s!r}')
        self.path = Path(bag)
        self.rate = float(rate)
        self.max_gap_s, self.ack_timeout_s = float(max_gap_s), float(ack_timeout_s)
        self.node = node
        self._reader = bag_format.open_reader(self.path)
        available = sorted({c.topic for c in self._reader.connections})
        wanted = list(topics) if topics else available
        unknown = [t for t in wanted if t not in available]
        if unknown:
            self._reader.close()
            raise BagError(f'{self.path}: no topic(s) {unknown} in the bag; it has {available}')
        self.connections = [c for c in self._reader.connections if c.topic in wanted]
        self.start_ns = self._reader.start_time + int(round(start_s * 1e9))
        self.end_ns = max(self._reader.end_time - 1, self.start_ns)
        if depth is None and not math.isfinite(self.rate):
            # No sleeping: a history that holds the bag, so nothing is overwritten unsent.
            depth = max([c.msgcount for c in self.connections] + [10])
        self.publishers: dict[str, Publisher] = {}
        for topic in wanted:
            conns = [c for c in self.connections if c.topic == topic]
            offers = [q for c in conns for q in getattr(c.ext, 'offered_qos_profiles', [])]
            cls = _message_class(conns[0].msgtype, self.path)
            window = min(sum(c.msgcount for c in conns), replay_pacing.RELIABLE_WINDOW)
            self.publishers[topic] = node.create_publisher(
                cls, topic, qos if qos is not None else _rclpy_qos(offers, depth, window))
        self._gate: replay_pacing.AckGate | None = None
        self._t = self.start_ns
        self._clock_pub = None
        if clock:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock

            self._clock_cls = Clock
            self._clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))

    def close(self) -> None:
        """Close the bag and destroy the publishers."""
        for pub in self.publishers.values():
            self.node.destroy_publisher(pub)
        if self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
        self.publishers = {}
        self._clock_pub = None
        if self._reader.is_open:
            self._reader.close()

    def __enter__(self) -> BagPlayer:
        """Use as a context manager."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close on exit."""
        self.close()

    @property
    def gaze_topics(self) -> list[str]:
        """The replayed topics of type PointStamped (the detector's input), else all."""
        gaze = sorted({c.topic for c in self.connections
                       if c.msgtype == bag_format.POINT_STAMPED})
        return gaze or list(self.publishers)

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 5.0,
                             topics: Sequence[str] | None = None) -> bool:
        """Wait until each (given) topic has ``count`` matched subscriptions."""
        deadline = time.monotonic() + timeout_s
        names = list(topics) if topics else list(self.publishers)
        while time.monotonic() < deadline:
            if all(self.publishers[t].get_subscription_count() >= count for t in names):
                return True
            time.sleep(0.01)
        return False

    def _publish_clock(self, t_ns: int) -> None:
        assert self._clock_pub is not None
        if not 0 <= t_ns < 2**31 * 10**9:
            raise BagError(f'{self.path}: a message at bag time {t_ns} ns cannot go on /clock '
                           '(a builtin_interfaces/Time holds 0 <= t < 2^31 s)')
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = t_ns // 10**9, t_ns % 10**9
        self._clock_pub.publish(msg)

    def _checked(self, messages: Iterator[Any], stats: ReplayStats) -> Iterator[Any]:
        """Yield from ``messages``; a read failure becomes a BagError naming the bag."""
        try:
            yield from messages
        except Exception as err:  # noqa: B902 - rosbags raises assorted errors on bad data
            raise BagError(f'{self.path}: cannot read the bag after {stats.messages} '
                           f'published message(s): {type(err).__name__}: {err}') from err

    def play(self, loop: bool = False, progress: bool = False,
             on_publish: Callable[[str, int, bytes, int], None] | None = None,
             should_stop: Callable[[], bool] | None = None) -> ReplayStats:
        """Publish the messages; return what was published.

        Each message is due at ``start + (t - t_first - skipped gaps) / rate`` on a
        monotonic clock (no accumulated drift); with ``rate`` inf there is no sleeping.
        A reliable publisher waits for its subscribers' acknowledgements before it has more
        than its history depth unacknowledged, so it never overwrites what a reliable subscriber
        has not received (``stats.pacing`` says how long that took).
        ``on_publish(topic, bag_time_ns, raw, wall_ns)`` is called after each publish, with
        the wall time just before it.
        Ctrl-C (KeyboardInterrupt) ends the replay with ``interrupted`` set.

        Raises:
            BagError: unreadable data; a full pass read other message counts than the
                bag's metadata.yaml states (a damaged data file).
        """
        stats = ReplayStats(per_topic=dict.fromkeys(self.publishers, 0))
        warn = _warn_line(progress)
        schedule = replay_pacing.Schedule(self.rate, self.max_gap_s, stats.pacing, warn)
        self._gate = replay_pacing.AckGate(self.publishers, self.ack_timeout_s, schedule, warn,
                                           should_stop)
        wall0 = time.perf_counter_ns()
        self._t = self.start_ns
        try:
            while not stats.interrupted:
                if not self._pass(stats, schedule, progress, on_publish, should_stop) \
                        or stats.interrupted:
                    break
                stats.loops += 1
                stats.bag_span_s += (self.end_ns - self.start_ns) / 1e9
                if not loop:
                    break
        except KeyboardInterrupt:
            stats.interrupted = True
        if stats.interrupted:
            stats.bag_span_s += (self._t - self.start_ns) / 1e9
        stats.wall_s = (time.perf_counter_ns() - wall0) / 1e9
        if progress:
            print(f'\rreplay: {stats.messages} messages in {stats.wall_s:.1f} s '
                  f'({stats.speed:.1f}x real time){" - interrupted" if stats.interrupted else ""}'
                  + ' ' * 10, file=sys.stderr)
        return stats

    def wait_for_acks(self, timeout_s: float = 5.0) -> bool:
        """Wait until reliable subscribers acknowledged everything published (or timeout)."""
        gate = self._gate or replay_pacing.AckGate(
            self.publishers, timeout_s, replay_pacing.Schedule(
                math.inf, replay_pacing.DEFAULT_MAX_GAP_S, replay_pacing.Pacing(), print),
            _warn_line(False))
        return gate.flush(timeout_s)

    # One function (about 45 lines): the per-message loop stays flat.
    def _pass(self, stats: ReplayStats, schedule: replay_pacing.Schedule, progress: bool,
              on_publish: Callable[[str, int, bytes, int], None] | None,
              should_stop: Callable[[], bool] | None) -> bool:
        """Publish the bag once; False when it holds no message from the start on."""
        span_ns = self.end_ns - self.start_ns
        last_clock = None
        self._t = self.start_ns
        counts = dict.fromkeys(self.publishers, 0)
        messages = self._checked(self._reader.messages(self.connections, start=self.start_ns),
                                 stats)
        first = next(messages, None)  # reading starts now, not on the clock
        schedule.begin(self.start_ns)
        if first is None:
            return False
        next_line = 0.0
        gate = self._gate
        assert gate is not None
        for conn, t, raw in itertools.chain([first], messages):
            self._t = t
            schedule.wait(t)
            if self._clock_pub is not None and t != last_clock:
                self._publish_clock(t)
                last_clock = t
                stats.clock_messages += 1
            data = raw if isinstance(raw, bytes) else bytes(raw)
            gate.admit(conn.topic)
            wall = time.perf_counter_ns()   # before the call: an answer may come during it
            self.publishers[conn.topic].publish(data)
            stats.messages += 1
            counts[conn.topic] += 1
            stats.per_topic[conn.topic] += 1
            if on_publish is not None:
                on_publish(conn.topic, t, data, wall)
            if progress and time.monotonic() >= next_line:
                next_line = time.monotonic() + 0.5
                done = (t - self.start_ns) / 1e9
                print(f'\rreplay {done:8.1f} / {span_ns / 1e9:.1f} s '
                      f'({100 * done / max(span_ns / 1e9, 1e-9):5.1f}%)  '
                      f'{stats.messages} msgs', end='', file=sys.stderr, flush=True)
            if should_stop is not None and should_stop():
                stats.interrupted = True
                return True
        schedule.end()
        if self.start_ns == self._reader.start_time:
            bag_files.check_counts(self.path, counts, self.connections)
        return True


def _warn_line(progress: bool) -> Callable[[str], None]:
    """Print a warning line on stderr (first ending the progress line)."""
    def warn(line: str) -> None:
        print(('\n' if progress else '') + line, file=sys.stderr, flush=True)
    return warn


def _scene_hook(node: Node, bag: Path | str) -> Callable[[str, int, bytes, int], None]:
    from gaze_object_detector.ros.scene_video import SyntheticSceneVideo

    info = bag_format.bag_recording_info(bag)
    if info is None:
        raise BagError(f'{bag}: --scene-video needs a bag written by `gaze-object-detector '
                       'convert` (it stores the ground truth and the scene size)')
    return SyntheticSceneVideo(node, info['width'], info['height']).on_publish


def _wait_for_gaze_subscribers(player: BagPlayer, wait_for: int, wait_timeout_s: float) -> None:
    gaze = player.gaze_topics
    print(f'replay: waiting up to {wait_timeout_s:g} s for {wait_for} subscriber(s) on '
          f'{", ".join(gaze)}', file=sys.stderr, flush=True)
    if player.wait_for_subscribers(wait_for, wait_timeout_s, topics=gaze):
        time.sleep(0.1)  # let the subscribers' side of discovery finish too
    else:
        print(f'warning: replay: no {wait_for} subscriber(s) on {", ".join(gaze)} after '
              f'{wait_timeout_s:g} s (--wait-timeout): publishing anyway; a detector that '
              'starts later misses the first messages', file=sys.stderr, flush=True)


def replay(bag: Path | str, rate: float = 1.0, loop: bool = False, clock: bool = False,
           start_s: float = 0.0, topics: Sequence[str] | None = None, wait_for: int = 1,
           wait_timeout_s: float = 10.0, progress: bool = True, ros_args: Sequence[str] = (),
           depth: int | None = None, scene_video: bool = False,
           max_gap_s: float = replay_pacing.DEFAULT_MAX_GAP_S,
           ack_timeout_s: float = replay_pacing.DEFAULT_ACK_TIMEOUT_S) -> ReplayStats:
    """Replay a bag on its own node (``gaze_bag_replay``) in a private rclpy context.

    Args:
        bag: Bag folder.
        rate: Speed factor; ``math.inf`` (or 0) = as fast as possible.
        loop, clock: Replay again and again until Ctrl-C; publish ``/clock``.
        start_s: Skip the first seconds.
        topics: Only these topics.
        wait_for: Wait for this many subscribers on the gaze topic(s) (the bag's
            PointStamped topics) before publishing; 0 = do not wait.
        wait_timeout_s: Give up waiting after this long, with a warning on stderr.
        progress: Print a progress line on stderr.
        ros_args: ROS arguments (``--ros-args ...``) for the node.
        depth: Publisher history depth instead of the recorded one.
        scene_video: Also publish synthetic scene frames (:class:`.SyntheticSceneVideo`).
        max_gap_s, ack_timeout_s: See :class:`BagPlayer`.

    Raises:
        BagError: not a bag, unreadable data, a rate or start outside the allowed range.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(args=['replay', *ros_args], context=context)
    node = None
    try:
        node = rclpy.create_node('gaze_bag_replay', context=context)
        with BagPlayer(bag, node, topics=topics, rate=math.inf if rate == 0 else rate,
                       start_s=start_s, clock=clock, depth=depth, max_gap_s=max_gap_s,
                       ack_timeout_s=ack_timeout_s) as player:
            if wait_for > 0:
                _wait_for_gaze_subscribers(player, wait_for, wait_timeout_s)
            try:
                stats = player.play(loop=loop, progress=progress,
                                    on_publish=_scene_hook(node, bag) if scene_video else None)
            except BagError:
                if progress:
                    print(file=sys.stderr)   # end the progress line before the error line
                raise
            if not stats.interrupted and not player.wait_for_acks(ack_timeout_s):
                print(f'warning: replay: not every reliable subscriber acknowledged the last '
                      f'messages within {ack_timeout_s:g} s', file=sys.stderr)
            return stats
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
