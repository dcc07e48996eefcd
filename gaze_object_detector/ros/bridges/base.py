"""What every gaze bridge node shares: parameters, the gaze publisher, diagnostics, reconnects.

A bridge subclasses :class:`BridgeNode`, names itself (:attr:`BridgeNode.NODE_NAME`), declares
its own parameters in :meth:`BridgeNode.declare_tracker` and implements
:meth:`BridgeNode.run_reader`, which
runs in its own thread (network I/O never blocks the executor), connects to the tracker,
keeps :attr:`BridgeNode.clock` current and calls :meth:`BridgeNode.publish_gaze` with the
sample time already mapped into the ROS clock. When the tracker goes away the reader
returns or raises; :meth:`BridgeNode._reader_loop` then waits with exponential backoff,
warns (throttled, with the count) and calls it again, until the node is destroyed.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaze_object_detector.core.detector import NS_PER_S
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.render import codec
from gaze_object_detector.ros.bridges.clock import ClockOffsetEstimator
from gaze_object_detector.ros.parameters import declare_parameter
from gaze_object_detector.ros.scene_video import ScenePublisher
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: The value of an invalid sample (x, y and z of a published gaze message).
NAN = math.nan


class BridgeError(GazeDetectorError):
    """A bridge's configuration is invalid (bad parameter, missing client library)."""


def pip_hint(requirement: str, requirements_file: str) -> str:
    """Return the pip command that installs ``requirement`` at the package's pinned version.

    The pin is read from ``requirements_file`` (installed into share/ with the package), so
    the hint names a command that works on an installed robot, not a source-tree script.
    """
    from gaze_object_detector.resources import share_path

    path = share_path(requirements_file)
    try:
        pins = [line.strip() for line in path.read_text().splitlines()
                if line.strip().startswith(f'{requirement}==')]
    except OSError:
        pins = []
    pinned = pins[0] if pins else requirement
    return (f"python3 -m pip install '{pinned}' (the version pinned in {path}; on Ubuntu "
            '24.04 add --user --break-system-packages, or use a venv: docs/robot.md)')


class TrackerUnavailable(Exception):
    """The tracker did not answer (raised inside the reader; leads to a reconnect)."""


@dataclasses.dataclass
class BridgeStats:
    """The counters of every bridge since start (diagnostics report them, and the rates).

    Attributes:
        published: Gaze samples published; ``invalid``: of them NaN (no gaze).
        duplicates: Duplicate or out-of-order samples (or scene frames) dropped.
        malformed: Messages from the tracker that could not be read.
        connects: Connections made; ``failures``: connections lost or refused.
        scene_skipped: Scene frames skipped while the encoder was busy (bridges with
            scene video that encode asynchronously).
    """

    published: int = 0
    invalid: int = 0
    duplicates: int = 0
    malformed: int = 0
    connects: int = 0
    failures: int = 0
    scene_skipped: int = 0


class BridgeNode(Node):
    """Base of the gaze bridges (see the module docstring)."""

    #: Human-readable tracker name, used in logs and diagnostics.
    TRACKER = 'eye tracker'
    #: The node's default name.
    NODE_NAME = 'gaze_bridge'

    def __init__(self, **kwargs: Any) -> None:
        """Declare the common and the tracker's parameters, then start the reader thread.

        Raises:
            BridgeError: A parameter is invalid, or the tracker's client library is missing
                (the node is destroyed first).
        """
        super().__init__(self.NODE_NAME, **kwargs)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        try:
            self._declare_common()
        except BridgeError:
            self.destroy_node()
            raise
        self.clock = ClockOffsetEstimator(self.clock_round_trips, self.clock_period_s)
        self.stats = BridgeStats()
        self.state = 'connecting'
        self._msg = PointStamped()
        self._msg.header.frame_id = self.frame_id
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.qos_depth,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
        self._pub = self.create_publisher(PointStamped, 'gaze', qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._diag_last = (time.monotonic(), dataclasses.replace(self.stats))
        self.create_timer(1.0, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            self.declare_tracker()
        except BridgeError:
            self.destroy_node()
            raise
        self._start()

    def declare_tracker(self) -> None:
        """Declare the tracker's own parameters (raise :class:`BridgeError` if invalid)."""

    def _declare_common(self) -> None:
        self.frame_id = self.declare('frame_id', 'scene_camera',
                                     'header.frame_id of the published gaze')
        if not self.frame_id:
            raise BridgeError('parameter frame_id: must not be empty (e.g. '
                              '-p frame_id:=scene_camera)')
        self.qos_depth = self.declare(
            'qos_depth', 10, 'history depth of the gaze publisher (sensor-data QoS: best '
            'effort, volatile)', low=1, high=100000)
        self.clock_period_s = self.declare(
            'clock_period_s', 10.0, 'seconds between re-estimations of the tracker clock '
            'offset', low=0.5, high=3600.0)
        self.clock_round_trips = self.declare(
            'clock_round_trips', 20, 'round trips per clock offset estimation (the shortest '
            'is kept)', low=1, high=1000)
        self.reconnect_max_s = self.declare(
            'reconnect_max_s', 5.0, 'longest wait between reconnection attempts (backoff '
            'doubles from 0.1 s up to this)', low=0.1, high=600.0)

    # ------------------------------------------------------------------ parameters

    def declare(self, name: str, default: Any, description: str, low: float | None = None,
                high: float | None = None) -> Any:
        """Declare a read-only parameter with its descriptor and range; return its value.

        Raises:
            BridgeError: The given value has the wrong type or lies outside the range.
        """
        return declare_parameter(self, name, default, description, True, low, high,
                                 BridgeError)

    def declare_scene_video(self) -> ScenePublisher | None:
        """Declare ``publish_scene_video``, ``scene_video_raw``, ``jpeg_quality``.

        Returns the scene publisher (on ``frame_id``), or None when the scene video is off.
        """
        on = self.declare('publish_scene_video', False, 'also publish the scene camera on '
                          'scene_image/compressed (sensor_msgs/CompressedImage, JPEG, stamped '
                          'with the frame time on the gaze clock)')
        raw = self.declare('scene_video_raw', False, 'with publish_scene_video: also publish '
                           'the raw frames on scene_image (sensor_msgs/Image; heavy)')
        quality = self.declare('jpeg_quality', 85, 'JPEG quality where the bridge encodes a '
                               'frame (a Pupil Core JPEG frame is passed on as it is)', low=1,
                               high=100)
        if not on:
            return None
        codec.require_pillow()
        return ScenePublisher(self, self.frame_id, raw=bool(raw), quality=int(quality))

    # ------------------------------------------------------------------ reader thread

    def _start(self) -> None:
        """Start the reader thread (the end of ``__init__``)."""
        self._thread = threading.Thread(target=self._reader_loop, name=f'{self.get_name()}'
                                        '_reader', daemon=True)
        self._thread.start()

    @property
    def stopping(self) -> bool:
        """Whether the node is shutting down (the reader must return soon)."""
        return self._stop.is_set()

    def run_reader(self) -> None:
        """Connect and stream until the tracker goes away or :attr:`stopping` (override)."""
        raise NotImplementedError

    def _wait_for_clock(self) -> None:
        """With ``use_sim_time``, warn and wait until ``/clock`` has given a time.

        Before the first ``/clock`` message the ROS clock reads 0: gaze would be stamped
        near 0 s, far from the recording it is meant to join.
        """
        if not self.get_parameter('use_sim_time').value:
            return
        while not self._stop.is_set() and self.ros_now_ns() == 0:
            self.state = 'waiting for /clock'
            self.get_logger().warning(
                'use_sim_time is true but no /clock has arrived: waiting before connecting '
                '(gaze would be stamped near 0 s); play a bag with --clock or set '
                'use_sim_time:=false', throttle_duration_sec=5.0)
            self._stop.wait(0.1)
        if self.state == 'waiting for /clock':
            self.state = 'connecting'

    def _reader_loop(self) -> None:
        delay = 0.1
        while not self._stop.is_set():
            try:
                self._wait_for_clock()
                self.run_reader()
                reason = 'the stream ended'
            except TrackerUnavailable as err:
                reason = str(err)
            except Exception as err:  # noqa: B902 - the reader must never die
                reason = f'{type(err).__name__}: {err}'
            if self._stop.is_set():
                break
            if self.state == 'streaming':
                delay = 0.1      # it was up: retry soon
            self.state = 'reconnecting'
            self.clock.reset()
            self.stats.failures += 1
            self.get_logger().warning(
                f'{self.TRACKER} unavailable ({reason}); retrying in {delay:.1f} s '
                f'({self.stats.failures} failures so far)', throttle_duration_sec=5.0)
            self._stop.wait(delay)
            delay = min(2.0 * delay, self.reconnect_max_s)

    def ros_now_ns(self) -> int:
        """Now on the node's ROS clock, in ns (the clock the stamps are in)."""
        return self.get_clock().now().nanoseconds

    # ------------------------------------------------------------------ output

    def publish_gaze(self, t_ns: int, x: float, y: float, z: float) -> None:
        """Publish one sample stamped ``t_ns`` (ROS clock); NaN x marks it invalid."""
        with self._lock:
            if self._stop.is_set():
                return
            msg = self._msg
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
            msg.point.x, msg.point.y, msg.point.z = x, y, z
            self._pub.publish(msg)
        stats = self.stats
        stats.published += 1
        if math.isnan(x):
            stats.invalid += 1

    def diagnostic_values(self) -> dict[str, Any]:
        """Bridge-specific key/values for /diagnostics (override to add)."""
        return {}

    def publish_diagnostics(self) -> None:
        """Publish rate, invalid share, clock offset, uncertainty and connection state."""
        now = time.monotonic()
        then, before = self._diag_last
        s = self.stats
        n = s.published - before.published
        rate = n / max(now - then, 1e-9)
        invalid = (s.invalid - before.invalid) / n if n else 0.0
        est = self.clock.estimate
        level = DiagnosticStatus.OK
        message = f'{self.state}, {rate:.1f} Hz gaze, {100 * invalid:.0f}% invalid'
        if self.state != 'streaming':
            level = DiagnosticStatus.ERROR if s.failures else DiagnosticStatus.WARN
        elif n == 0:
            level, message = DiagnosticStatus.WARN, 'connected, but no gaze for 1 s'
        values = {
            'connection': self.state,
            'gaze rate (Hz)': f'{rate:.2f}',
            'invalid share, last period': f'{invalid:.3f}',
            'samples published': s.published,
            'invalid samples published (NaN)': s.invalid,
            'duplicate or out-of-order samples dropped': s.duplicates,
            'malformed messages dropped': s.malformed,
            'connections': s.connects,
            'connection failures': s.failures,
            'clock offset (s)': 'unknown' if est is None else f'{est.offset_ns / NS_PER_S:.9f}',
            'clock offset uncertainty (ms)': 'unknown' if est is None else
            f'{est.uncertainty_ns / 1e6:.3f}',
            'clock round trip (ms)': 'unknown' if est is None else f'{est.rtt_ns / 1e6:.3f}',
            'clock last step (ms)': 'unknown' if est is None else f'{est.step_ns / 1e6:.3f}',
            'clock estimations': self.clock.rounds,
            'frame_id': self.frame_id,
            **self.diagnostic_values(),
        }
        status = DiagnosticStatus(level=level, name=f'{self.get_fully_qualified_name()}: '
                                  f'{self.TRACKER} bridge', message=message,
                                  hardware_id=self.frame_id)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(array)
        self._diag_last = (now, dataclasses.replace(s))

    def destroy_node(self) -> None:
        """Stop the reader thread (it closes its sockets), then destroy the node."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        with self._lock:
            super().destroy_node()
