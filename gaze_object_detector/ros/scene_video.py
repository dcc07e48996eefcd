"""Scene video messages: ``scene_image/compressed`` (JPEG) and ``scene_image`` (raw).

:class:`ScenePublisher` is what a source of scene frames (the bridges, ``replay
--scene-video``) publishes through: JPEG on ``scene_image/compressed``
(sensor_msgs/CompressedImage, ``format`` ``'jpeg'``), and the raw image on ``scene_image``
(sensor_msgs/Image) only when asked, because raw video is heavy (a Neon's 1600 x 1200 bgr8 at
30 Hz is about 170 MB/s). Frames are stamped with their own time on the ROS clock (the gaze
mapping) and use the sensor-data QoS (best effort); a bridge declares its scene parameters
with ``BridgeNode.declare_scene_video``. The conversions from messages to RGB arrays serve
the overlay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gaze_object_detector.render import codec
from gaze_object_detector.ros.conversions import ns_to_stamp
import numpy as np
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image

if TYPE_CHECKING:
    from rclpy.node import Node

RAW_TOPIC = 'scene_image'
COMPRESSED_TOPIC = 'scene_image/compressed'


def image_message(pixels: np.ndarray, encoding: str, t_ns: int, frame_id: str) -> Image:
    """Make a ``sensor_msgs/Image`` of ``pixels`` ((h, w, 3) or (h, w)) as they are laid out."""
    height, width = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    msg = Image(height=height, width=width, encoding=encoding, step=width * channels,
                data=np.ascontiguousarray(pixels).tobytes())
    ns_to_stamp(t_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    return msg


def compressed_message(jpeg: bytes, t_ns: int, frame_id: str) -> CompressedImage:
    """Make a ``sensor_msgs/CompressedImage`` (format ``'jpeg'``)."""
    msg = CompressedImage(format='jpeg', data=jpeg)
    ns_to_stamp(t_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    return msg


def rgb_from_image(msg: Image) -> np.ndarray:
    """Read a ``sensor_msgs/Image`` (bgr8, rgb8 or mono8) into an RGB array (ImageError)."""
    return codec.to_rgb(msg.data, msg.width, msg.height, msg.step, msg.encoding)


def rgb_from_compressed(msg: CompressedImage) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG or PNG) into an RGB array (ImageError)."""
    return codec.decode_jpeg(msg.data)


class ScenePublisher:
    """Publishes scene frames on ``scene_image/compressed`` and, if ``raw``, ``scene_image``.

    Args:
        node: The node that owns the publishers.
        frame_id: ``header.frame_id`` of the frames.
        raw: Also publish the raw image.
        quality: JPEG quality where a frame must be encoded (1..100).
    """

    def __init__(self, node: Node, frame_id: str, raw: bool = False, quality: int = 85) -> None:
        """Create the publishers."""
        self.frame_id = frame_id
        self.quality = int(quality)
        self.compressed = node.create_publisher(CompressedImage, COMPRESSED_TOPIC,
                                                qos_profile_sensor_data)
        self.raw = node.create_publisher(Image, RAW_TOPIC, qos_profile_sensor_data) \
            if raw else None
        self.published = 0

    def publish_jpeg(self, t_ns: int, jpeg: bytes) -> None:
        """Publish a frame that is already JPEG (decoded only for the raw topic)."""
        self.compressed.publish(compressed_message(jpeg, t_ns, self.frame_id))
        if self.raw is not None:
            rgb = codec.decode_jpeg(jpeg)
            self.raw.publish(image_message(rgb[:, :, ::-1], 'bgr8', t_ns, self.frame_id))
        self.published += 1

    def publish_pixels(self, t_ns: int, pixels: np.ndarray, encoding: str) -> None:
        """Publish raw pixels (``'bgr8'`` (h, w, 3), ``'rgb8'`` or ``'mono8'`` (h, w))."""
        if encoding == 'bgr8':
            rgb = pixels[:, :, ::-1]
        elif encoding in ('rgb8', 'mono8'):
            rgb = pixels
        else:
            raise codec.ImageError(f'scene frame encoding {encoding!r} is not supported')
        self.compressed.publish(compressed_message(codec.encode_jpeg(rgb, self.quality), t_ns,
                                                   self.frame_id))
        if self.raw is not None:
            self.raw.publish(image_message(pixels, encoding, t_ns, self.frame_id))
        self.published += 1


class SyntheticSceneVideo:
    """``replay --scene-video``: one synthetic frame per ground-truth scene frame of a bag.

    Passed as the player's ``on_publish`` hook: at each ``/gaze_object/ground_truth/detected``
    (one per scene frame) it publishes :func:`~..data.simulate.scene.render_scene` stamped
    with the frame time, with the frame's box from ``/gaze_object/ground_truth/bbox`` (the
    next message, same time) when the frame has one.
    """

    def __init__(self, node: Node, width: int, height: int, frame_id: str = 'scene_camera',
                 raw: bool = False) -> None:
        """Create the scene publisher (Pillow is needed: ImageError)."""
        from gaze_object_detector.bags import format as bag_format
        from rclpy.serialization import deserialize_message

        from gaze_object_detector.data.simulate.scene import check_scene_size

        check_scene_size(width, height)
        codec.require_pillow()
        self._bag = bag_format
        self._decode = deserialize_message
        self.width, self.height = int(width), int(height)
        self.publisher = ScenePublisher(node, frame_id, raw=raw)
        self._pending: int | None = None

    def _publish(self, t_ns: int, box: tuple[float, float, float, float] | None) -> None:
        from gaze_object_detector.data.simulate.scene import render_scene

        self.publisher.publish_pixels(t_ns, render_scene(self.width, self.height, box), 'rgb8')

    def on_publish(self, topic: str, t_ns: int, raw: bytes, wall_ns: int) -> None:
        """Publish the frame of a ground-truth message (the player's hook)."""
        from geometry_msgs.msg import PolygonStamped
        from std_msgs.msg import Bool

        if topic == self._bag.GT_DETECTED_TOPIC:
            if self._pending is not None:   # a boxed frame whose box was not replayed
                self._publish(self._pending, None)
            self._pending = None
            if self._decode(raw, Bool).data:
                self._pending = t_ns
            else:
                self._publish(t_ns, None)
        elif topic == self._bag.GT_BBOX_TOPIC and self._pending is not None:
            p = self._decode(raw, PolygonStamped).polygon.points
            xs, ys = [q.x for q in p], [q.y for q in p]
            self._publish(self._pending, (min(xs), min(ys), max(xs), max(ys)) if p else None)
            self._pending = None
