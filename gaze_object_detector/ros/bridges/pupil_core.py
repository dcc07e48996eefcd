"""Pupil Core -> ``gaze`` (geometry_msgs/PointStamped), over the Pupil Capture Network API.

The reader thread asks Pupil Remote (ZMQ REQ, ``port``) for ``SUB_PORT``, estimates the
Pupil-time -> ROS-clock offset with Remote's ``t`` command (minimum round trip of
``clock_round_trips``, again every ``clock_period_s``), and subscribes to ``topic`` (default
``gaze.``: ``gaze.3d.0.``, ``gaze.3d.1.``, ``gaze.3d.01.``, ``gaze.2d.*``) on the IPC
backbone. Each message is ``[topic, msgpack payload]`` with ``norm_pos`` (normalised, origin
bottom-left), ``confidence``, ``timestamp`` (Pupil time, s) and, from the 3D mapper,
``gaze_point_3d`` (mm). They become pixels with the origin top-left, depth in metres (the
same conversion as ``import pupil-core``) and a stamp on the ROS clock. When Remote stops
answering (a liveness probe each second without gaze, and the clock rounds) the bridge
reconnects with backoff.

With ``publish_scene_video`` the bridge also subscribes to ``frame.world``, the Frame
Publisher plugin's scene frames (``[topic, msgpack header, frame bytes]``; the header has
``format``, ``width``, ``height``, ``timestamp``). Unless ``frame_format`` is empty it first
asks Pupil Remote to start that plugin in ``frame_format`` (a ``start_plugin``
notification). JPEG frames are passed on as they are; BGR and gray frames are encoded
(:mod:`..scene_video`); YUV frames are dropped with a warning. Frames are stamped on the
same clock mapping as gaze.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from gaze_object_detector.render.codec import ImageError
from gaze_object_detector.ros.bridges.base import (BridgeError, BridgeNode, NAN,
                                                   TrackerUnavailable)
from gaze_object_detector.ros.harness import run_node
from gaze_object_detector.ros.scene_video import ScenePublisher
import numpy as np

try:
    import msgpack
    import zmq
except ImportError:   # the detector runs without them; the bridge says what is missing
    msgpack = zmq = None  # type: ignore[assignment]  # checked before first use

NODE_NAME = 'pupil_core_bridge'
WORLD_TOPIC = b'frame.world'
#: Frame Publisher formats the bridge reads (``yuv`` is not among them).
FRAME_FORMATS = ('jpeg', 'bgr', 'gray')


def gaze_to_pixels(datum: dict, width: int, height: int, min_confidence: float
                   ) -> tuple[float, float, float]:
    """Convert one Pupil gaze datum to (x px, y px, z m), all NaN when not confident.

    ``x = nx * width``, ``y = (1 - ny) * height`` (``norm_pos`` has its origin
    bottom-left), ``z = gaze_point_3d[2] / 1000`` where the 3D mapper gives a positive
    finite value, else NaN: the conversion of ``gaze-object-detector import pupil-core``.

    Raises:
        KeyError, TypeError, ValueError: ``norm_pos`` or ``confidence`` is missing or not
            numeric.
    """
    nx, ny = (float(v) for v in datum['norm_pos'])
    if not float(datum['confidence']) >= min_confidence:
        return NAN, NAN, NAN
    x, y = nx * width, (1.0 - ny) * height
    if not (math.isfinite(x) and math.isfinite(y)):
        return NAN, NAN, NAN
    point = datum.get('gaze_point_3d')
    z = NAN
    if point is not None and len(point) == 3:
        z = float(point[2]) / 1000.0
        if not (math.isfinite(z) and z > 0):
            z = NAN
    return x, y, z


class PupilCoreBridge(BridgeNode):
    """Publishes Pupil Capture's gaze on ``gaze`` (see the module docstring)."""

    TRACKER = 'Pupil Core'
    NODE_NAME = NODE_NAME

    def declare_tracker(self) -> None:
        """Declare this tracker's parameters (raise BridgeError if invalid)."""
        self.host = self.declare('host', '127.0.0.1', 'address of the machine running Pupil '
                                 'Capture (or Service)')
        self.port = self.declare('port', 50020, 'Pupil Remote port (Pupil Capture: Network '
                                 'API plugin)', low=1, high=65535)
        self.min_confidence = self.declare(
            'min_confidence', 0.6, 'samples below this confidence are published as NaN',
            low=0.0, high=1.0)
        self.width = self.declare('image_width', 1280, 'scene camera width in pixels',
                                  low=1, high=65535)
        self.height = self.declare('image_height', 720, 'scene camera height in pixels',
                                   low=1, high=65535)
        self.topic = self.declare('topic', 'gaze.', 'IPC backbone topic prefix to subscribe '
                                  "('gaze.3d.01.' for binocular 3D gaze only)")
        self.timeout_s = self.declare('request_timeout_s', 1.0, 'seconds to wait for Pupil '
                                      'Remote to answer a request', low=0.01, high=60.0)
        if not self.host.strip():
            raise BridgeError('parameter host: must not be empty (e.g. -p host:=127.0.0.1)')
        if not self.topic.startswith('gaze'):
            raise BridgeError(f'parameter topic: {self.topic!r} is not a gaze topic (use '
                              "'gaze.' or e.g. 'gaze.3d.01.')")
        self.frame_format = self.declare(
            'frame_format', 'jpeg', "with publish_scene_video: start Pupil Capture's Frame "
            "Publisher in this format (jpeg, bgr or gray; '' leaves the plugin as it is)")
        if self.frame_format not in ('', *FRAME_FORMATS):
            raise BridgeError(f'parameter frame_format: {self.frame_format!r} is not one of '
                              "jpeg, bgr, gray or ''")
        try:
            self.scene = self.declare_scene_video()
        except ImageError as err:
            raise BridgeError(str(err)) from None
        self._last_frame_t = -1
        if zmq is None or msgpack is None:
            raise BridgeError('the Pupil Core bridge needs pyzmq and msgpack: pip install '
                              '-r requirements.txt (or apt install python3-zmq '
                              'python3-msgpack)')
        self._ctx = zmq.Context()
        self._last: dict[bytes, int] = {}
        self.endpoint = f'tcp://{self.host}:{self.port}'

    # ------------------------------------------------------------------ reader thread

    def _request(self, req: Any, command: str) -> str:
        try:
            req.send_string(command)
            return req.recv_string()
        except zmq.Again:
            raise TrackerUnavailable(f'Pupil Remote at {self.endpoint} did not answer '
                                     f'{command!r} within {self.timeout_s:g} s') from None

    def _pupil_time_ns(self, req: Any) -> int:
        answer = self._request(req, 't')
        try:
            return int(round(float(answer) * 1e9))
        except ValueError:
            raise TrackerUnavailable(f'Pupil Remote answered {answer[:40]!r} to t (expected '
                                     'Pupil time in seconds)') from None

    def _start_frame_publisher(self, req: Any) -> None:
        """Ask Pupil Remote to start the Frame Publisher in ``frame_format``."""
        note = {'subject': 'start_plugin', 'name': 'Frame_Publisher',
                'args': {'format': self.frame_format}}
        try:
            req.send_multipart([b'notify.start_plugin', msgpack.packb(note, use_bin_type=True)])
            req.recv_string()
        except zmq.Again:
            raise TrackerUnavailable(f'Pupil Remote at {self.endpoint} did not answer the '
                                     'start_plugin notification') from None

    def _measure(self, req: Any) -> None:
        self.clock.measure(self.ros_now_ns, lambda: self._pupil_time_ns(req))

    def run_reader(self) -> None:
        """Connect to Pupil Remote, estimate the clock, subscribe and stream."""
        timeout_ms = int(self.timeout_s * 1000)
        req = self._ctx.socket(zmq.REQ)
        sub = self._ctx.socket(zmq.SUB)
        try:
            for sock in (req, sub):
                sock.setsockopt(zmq.LINGER, 0)
            req.setsockopt(zmq.RCVTIMEO, timeout_ms)
            req.setsockopt(zmq.SNDTIMEO, timeout_ms)
            req.connect(self.endpoint)
            sub_port = self._request(req, 'SUB_PORT').strip()
            if not sub_port.isdigit():
                raise TrackerUnavailable(f'Pupil Remote answered {sub_port[:40]!r} to '
                                         'SUB_PORT (expected a port number)')
            self._measure(req)
            sub.connect(f'tcp://{self.host}:{sub_port}')
            sub.setsockopt_string(zmq.SUBSCRIBE, self.topic)
            if self.scene is not None:
                if self.frame_format:
                    self._start_frame_publisher(req)
                sub.setsockopt(zmq.SUBSCRIBE, WORLD_TOPIC)
            self.stats.connects += 1
            self.state = 'streaming'
            est = self.clock.current()
            self.get_logger().info(
                f'connected to Pupil Remote {self.endpoint} (SUB port {sub_port}); clock '
                f'offset {est.offset_ns / 1e9:.6f} s +- {est.uncertainty_ns / 1e6:.3f} ms')
            self._stream(req, sub)
        finally:
            req.close(linger=0)
            sub.close(linger=0)

    def _stream(self, req: Any, sub: Any) -> None:
        poller = zmq.Poller()
        poller.register(sub, zmq.POLLIN)
        last_data = time.monotonic()
        while not self.stopping:
            if self.clock.due(self.ros_now_ns()):
                self._measure(req)
            if poller.poll(100):
                last_data = time.monotonic()
                while True:
                    try:
                        frames = sub.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    self.handle_message(frames)
            elif time.monotonic() - last_data > 1.0:
                self._pupil_time_ns(req)   # liveness probe: raises when Remote is gone
                last_data = time.monotonic()

    def handle_message(self, frames: list[bytes]) -> None:
        """Convert and publish one ``[topic, payload, ...]`` message (drops bad ones)."""
        if frames and frames[0] == WORLD_TOPIC:
            self.handle_frame(frames)
            return
        try:
            topic = frames[0]
            datum = msgpack.unpackb(frames[1], raw=False)
            t_ns = self.clock.current().to_ros(int(round(float(datum['timestamp']) * 1e9)))
            x, y, z = gaze_to_pixels(datum, self.width, self.height, self.min_confidence)
        except Exception as err:  # noqa: B902 - a bad message must never stop the reader
            self.stats.malformed += 1
            self.get_logger().warning(
                f'gaze message dropped ({type(err).__name__}: {err}); '
                f'{self.stats.malformed} so far', throttle_duration_sec=5.0)
            return
        last = self._last.get(topic)
        if last is not None and t_ns <= last:
            self.stats.duplicates += 1
            return
        self._last[topic] = t_ns
        self.publish_gaze(t_ns, x, y, z)

    def handle_frame(self, frames: list[bytes]) -> None:
        """Publish one ``frame.world`` message as a scene frame (drops bad ones)."""
        scene = self.scene
        if scene is None:
            return
        try:
            header = msgpack.unpackb(frames[1], raw=False)
            t_ns = self.clock.current().to_ros(int(round(float(header['timestamp']) * 1e9)))
            if t_ns <= self._last_frame_t:
                self.stats.duplicates += 1
                return
            self._publish_frame(scene, t_ns, header, frames[2])
            self._last_frame_t = t_ns
        except Exception as err:  # noqa: B902 - a bad frame must never stop the reader
            self.stats.malformed += 1
            self.get_logger().warning(
                f'scene frame dropped ({type(err).__name__}: {err}); {self.stats.malformed} '
                'malformed messages so far', throttle_duration_sec=5.0)

    def _publish_frame(self, scene: ScenePublisher, t_ns: int, header: dict[str, Any],
                       data: bytes) -> None:
        fmt = header.get('format')
        if fmt == 'jpeg':
            scene.publish_jpeg(t_ns, bytes(data))
            return
        if fmt not in ('bgr', 'gray'):
            raise ImageError(f'Frame Publisher format {fmt!r} is not supported (set it to '
                             'JPEG or BGR, or -p frame_format:=jpeg)')
        width, height = int(header['width']), int(header['height'])
        shape = (height, width, 3) if fmt == 'bgr' else (height, width)
        pixels = np.frombuffer(data, np.uint8, count=math.prod(shape)).reshape(shape)
        scene.publish_pixels(t_ns, pixels, 'bgr8' if fmt == 'bgr' else 'mono8')

    def diagnostic_values(self) -> dict[str, Any]:
        """Add the Pupil Remote endpoint, the image size and the scene frames published."""
        values = {'Pupil Remote': self.endpoint, 'topic': self.topic,
                  'image size': f'{self.width}x{self.height}'}
        if self.scene is not None:
            values['scene frames published'] = self.scene.published
        return values

    def destroy_node(self) -> None:
        """Stop the reader, then close the ZMQ context."""
        super().destroy_node()
        ctx = getattr(self, '_ctx', None)
        if ctx is not None:
            ctx.term()


def main(args: list[str] | None = None) -> int:
    """Run the Pupil Core bridge until interrupted (1 and a [FATAL] line on bad config)."""
    return run_node(PupilCoreBridge, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
