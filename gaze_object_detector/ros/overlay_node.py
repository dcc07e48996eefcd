"""The ``scene_overlay`` node: the scene camera with gaze, box, flag and score drawn on it.

Subscribes to ``scene_image`` (sensor_msgs/Image: bgr8, rgb8 or mono8) and
``scene_image/compressed`` (sensor_msgs/CompressedImage, JPEG or PNG), ``gaze``
(geometry_msgs/PointStamped) and the detector's output: ``detections``
(vision_msgs/Detection2DArray, when installed) or, without it, ``object_bbox_stamped``
(geometry_msgs/PolygonStamped) and ``object_score`` (std_msgs/Float32). Frames, gaze and
detections are paired by stamp (:mod:`..render.pairing`), never by arrival order; the
frames are drawn with Pillow (:mod:`..render.overlay`) and published as ``scene_overlay``
(sensor_msgs/Image bgr8, the input's size, stamp and frame_id) and
``scene_overlay/compressed`` (JPEG). ``object_score`` carries no stamp: beside a legacy box
the newest score is shown; ``detections`` carries the score of each box itself.
"""

from __future__ import annotations

from collections.abc import Callable
import math
import queue
import sys
import threading
import time
from typing import Any, Union

from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.render import codec
from gaze_object_detector.render.overlay import draw_overlay
from gaze_object_detector.render.pairing import OverlayContent, OverlayPairing
from gaze_object_detector.ros import conversions, scene_video
from gaze_object_detector.ros.harness import run_node
from gaze_object_detector.ros.parameters import declare_parameter
from geometry_msgs.msg import PointStamped, PolygonStamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float32

#: A scene frame as it arrives, and the function that decodes it to RGB.
SceneMsg = Union[Image, CompressedImage]
Frame = tuple[SceneMsg, Callable[[Any], np.ndarray]]

NODE_NAME = 'scene_overlay'


class SceneOverlay(Node):
    """Draws gaze and detections on the scene video (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, then create subscriptions, publishers and the timer.

        Raises:
            GazeDetectorError: A parameter is invalid or Pillow is missing.
        """
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._declare_parameters()
            codec.require_pillow()
        except GazeDetectorError:
            self.destroy_node()
            raise
        self.pairing = OverlayPairing(self.trail_s, self.max_wait_s, self.detection_max_age_s,
                                      wait_for_detections=False)
        self.bad_frames = 0
        self._score = math.nan
        self._pub = self.create_publisher(Image, 'scene_overlay', 5)
        self._pub_jpeg = self.create_publisher(CompressedImage, 'scene_overlay/compressed', 5) \
            if self.publish_compressed else None
        sensor = qos_profile_sensor_data
        self.create_subscription(Image, scene_video.RAW_TOPIC, self._on_image, sensor)
        self.create_subscription(CompressedImage, scene_video.COMPRESSED_TOPIC,
                                 self._on_compressed, sensor)
        self.create_subscription(PointStamped, 'gaze', self._on_gaze,
                                 self.gaze_queue(sensor))
        if conversions.VISION_MSGS:
            self.create_subscription(conversions.Detection2DArray, 'detections',
                                     self._on_detections, 100)
        self.create_subscription(PolygonStamped, 'object_bbox_stamped', self._on_box, 100)
        self.create_subscription(Float32, 'object_score', self._on_score, 100)
        # Decoding and drawing run in a worker thread: the executor takes one message per
        # subscription per round, so slow callbacks would hold the gaze back.
        self._work: queue.Queue = queue.Queue(maxsize=10)   # at most 10 frames behind
        self._worker = threading.Thread(target=self._draw_loop, daemon=True)
        self._worker.start()
        self.create_timer(0.01, self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _declare(self, name: str, default: Any, description: str, low: float | None = None,
                 high: float | None = None) -> Any:
        return declare_parameter(self, name, default, description, True, low, high)

    def _declare_parameters(self) -> None:
        self.trail_s = self._declare('trail_s', 0.5, 'seconds of gaze drawn as the trail',
                                     0.0, 10.0)
        self.max_wait_s = self._declare(
            'max_wait_s', 0.3, 'wall seconds a frame waits for gaze and detections stamped '
            'at or after it before it is drawn with what has arrived', 0.0, 10.0)
        self.detection_max_age_s = self._declare(
            'detection_max_age_s', 0.5, 'a detection more than this older than the frame is '
            'not shown', 0.001, 60.0)
        self.publish_compressed = self._declare('publish_compressed', True, 'also publish '
                                                'scene_overlay/compressed (JPEG)')
        self.jpeg_quality = self._declare('jpeg_quality', 85, 'JPEG quality of '
                                          'scene_overlay/compressed', 1, 100)

    @staticmethod
    def gaze_queue(sensor: QoSProfile) -> QoSProfile:
        """Return the gaze subscription's QoS: sensor data (best effort), a deep queue."""
        return QoSProfile(history=sensor.history, depth=1000, reliability=sensor.reliability)

    # ------------------------------------------------------------------ inputs

    def _on_gaze(self, msg: PointStamped) -> None:
        t = conversions.stamp_ns(msg.header.stamp)
        if t is not None:
            self.pairing.add_gaze(t, msg.point.x, msg.point.y)

    def _on_detections(self, msg: Any) -> None:
        t, _, detected, score, box = conversions.detection_from_array(msg)
        self.pairing.wait_for_detections = True   # stamped at every evaluation
        self.pairing.add_detection(t, detected, score, box)

    def _on_box(self, msg: PolygonStamped) -> None:
        t = conversions.stamp_ns(msg.header.stamp)
        points = msg.polygon.points
        if t is None or len(points) < 2 or self.pairing.wait_for_detections:
            return   # with detections arriving, the legacy topics are not needed
        xs, ys = [p.x for p in points], [p.y for p in points]
        self.pairing.add_detection(t, True, self._score, (min(xs), min(ys), max(xs), max(ys)))

    def _on_score(self, msg: Float32) -> None:
        self._score = float(msg.data)

    def _on_image(self, msg: Image) -> None:
        self._add_frame(msg, scene_video.rgb_from_image)

    def _on_compressed(self, msg: CompressedImage) -> None:
        self._add_frame(msg, scene_video.rgb_from_compressed)

    def _add_frame(self, msg: SceneMsg, decode: Callable[[Any], np.ndarray]) -> None:
        t = conversions.stamp_ns(msg.header.stamp)
        if t is None:
            self._bad(f'stamp nanosec {msg.header.stamp.nanosec} is out of range')
            return
        self.pairing.add_frame(t, (msg, decode), time.monotonic())

    def _bad(self, why: str) -> None:
        self.bad_frames += 1
        self.get_logger().warning(f'scene frame dropped: {why} ({self.bad_frames} so far)',
                                  throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ output

    def _flush(self) -> None:
        for item in self.pairing.ready(time.monotonic()):
            try:
                self._work.put_nowait(item)
            except queue.Full:   # drawing is behind: skip this frame
                pass

    def _draw_loop(self) -> None:
        while True:
            item = self._work.get()
            if item is None:
                return
            try:
                self._draw(*item)
            except codec.ImageError as err:
                self._bad(str(err))
            except Exception as err:  # noqa: B902 - one bad frame never ends the drawing
                self._bad(f'{type(err).__name__}: {err}')

    def _draw(self, t: int, frame: Frame, content: OverlayContent) -> None:
        msg, decode = frame
        rgb = decode(msg)
        frame_id = msg.header.frame_id
        drawn = draw_overlay(rgb, content)
        self._pub.publish(scene_video.image_message(drawn[:, :, ::-1], 'bgr8', t, frame_id))
        if self._pub_jpeg is not None:
            self._pub_jpeg.publish(scene_video.compressed_message(
                codec.encode_jpeg(drawn, self.jpeg_quality), t, frame_id))

    def destroy_node(self) -> None:
        """Stop the drawing thread, then destroy the node."""
        work = getattr(self, '_work', None)
        if work is not None:
            while True:
                try:
                    work.get_nowait()
                except queue.Empty:
                    break
            work.put(None)
            self._worker.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the overlay node until interrupted (1 and a [FATAL] line on bad parameters)."""
    return run_node(SceneOverlay, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
