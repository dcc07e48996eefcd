"""Conversions between core types (:class:`~..core.detector.Detection`) and ROS messages.

The output messages are made once and refilled per evaluation (:class:`DetectionMessages`,
:class:`LegacyMessages`); rclpy serializes them at publish (a hand-written CDR encoder saved
about 24 us of CPU per message and was removed: ``bench node`` showed no gain worth its
byte offsets).
``vision_msgs`` is optional (an apt package on robots, not a wheel): :data:`VISION_MSGS` is
False when it does not import; :class:`DetectionMessages` and the ``detections`` publisher
need it.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from typing import Any, Protocol, TypeVar

from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401 - the node's publisher type
from gaze_object_detector.core.detection import Detection
from gaze_object_detector.core.detector import NS_PER_S
from geometry_msgs.msg import Point32, PolygonStamped
from sensor_msgs.msg import Image, RegionOfInterest
from std_msgs.msg import Bool, Float32

try:
    from vision_msgs.msg import Detection2D, Detection2DArray, ObjectHypothesisWithPose
    VISION_MSGS = True
except ImportError:  # not installed: the node publishes the legacy topics only
    VISION_MSGS = False


class Time(Protocol):
    """A ``builtin_interfaces/Time`` (a header's stamp), as read and written here."""

    sec: int
    nanosec: int


_Stamp = TypeVar('_Stamp', bound=Time)

#: ``results[0].hypothesis.class_id`` of a detection.
CLASS_ID = 'object'


def stamp_ns(stamp: Time) -> int | None:
    """Convert a ``builtin_interfaces/Time`` to ns; None when ``nanosec`` is out of range."""
    nanosec = stamp.nanosec
    if nanosec >= NS_PER_S:
        return None
    return stamp.sec * NS_PER_S + nanosec


def ns_to_stamp(t_ns: int, stamp: _Stamp) -> _Stamp:
    """Write ``t_ns`` into a ``builtin_interfaces/Time`` (in place); return it."""
    stamp.sec, stamp.nanosec = divmod(int(t_ns), NS_PER_S)
    return stamp


def detection_from_array(msg: Detection2DArray) -> tuple[
        int, str, bool, float, tuple[float, float, float, float] | None]:
    """Read a ``Detection2DArray``: ``(stamp ns, frame_id, detected, score, x1 y1 x2 y2)``."""
    t = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
    if not msg.detections:
        return t, msg.header.frame_id, False, math.nan, None
    det = msg.detections[0]
    bbox = det.bbox
    cx, cy = bbox.center.position.x, bbox.center.position.y
    half_w, half_h = bbox.size_x / 2.0, bbox.size_y / 2.0
    score = det.results[0].hypothesis.score if det.results else math.nan
    return (t, msg.header.frame_id, True, float(score),
            (cx - half_w, cy - half_h, cx + half_w, cy + half_h))


class DetectionMessages:
    """One ``vision_msgs/Detection2DArray`` per evaluation, refilled in place.

    The array is empty when no object is detected (or the box was not finite); otherwise
    it holds one ``Detection2D``: bbox centre and size in pixels (theta 0) and
    ``results[0].hypothesis`` = (``'object'``, score; NaN for a model without a score).
    """

    def __init__(self) -> None:
        """Make the messages (requires :data:`VISION_MSGS`)."""
        self.array = Detection2DArray()
        det = Detection2D()
        hyp = ObjectHypothesisWithPose()
        hyp.hypothesis.class_id = CLASS_ID
        det.results = [hyp]
        self._det, self._hyp = det, hyp.hypothesis
        self._bbox = det.bbox
        self._one = [det]
        self._none: list[Detection2D] = []

    def fill(self, detection: Detection, stamp: Time, frame_id: str) -> Detection2DArray:
        """Fill the array for ``detection`` with the input's stamp and frame; return it."""
        array = self.array
        header = array.header
        header.stamp = stamp
        header.frame_id = frame_id
        box = detection.box
        if box is None:
            array.detections = self._none
            return array
        det = self._det
        det.header.stamp = stamp
        det.header.frame_id = frame_id
        x1, y1, x2, y2 = box
        bbox = self._bbox
        position = bbox.center.position
        position.x = (x1 + x2) / 2.0
        position.y = (y1 + y2) / 2.0
        bbox.size_x = x2 - x1
        bbox.size_y = y2 - y1
        self._hyp.score = detection.score
        array.detections = self._one
        return array


class LegacyMessages:
    """The simple topics: Bool, Float32 score, RegionOfInterest and PolygonStamped box."""

    def __init__(self, grid: int) -> None:
        """Make the messages; ``grid`` is the heatmap image's side in cells."""
        self.detected = Bool()
        self.score = Float32()
        self.roi = RegionOfInterest()
        self.polygon = PolygonStamped()
        self.polygon.polygon.points = [Point32() for _ in range(4)]
        self.image = Image()
        self.image.height = self.image.width = self.image.step = grid
        self.image.encoding = 'mono8'

    def fill_box(self, box: tuple[float, float, float, float], stamp: Time,
                 frame_id: str) -> tuple[RegionOfInterest, PolygonStamped]:
        """Fill the ROI (rounded pixels) and the stamped polygon (corners); return both."""
        x1, y1, x2, y2 = box
        roi = self.roi
        roi.x_offset = int(round(x1))
        roi.y_offset = int(round(y1))
        roi.width = int(round(x2)) - roi.x_offset
        roi.height = int(round(y2)) - roi.y_offset
        polygon = self.polygon
        polygon.header.stamp = stamp
        polygon.header.frame_id = frame_id
        for point, (x, y) in zip(polygon.polygon.points,
                                 ((x1, y1), (x2, y1), (x2, y2), (x1, y2))):
            point.x = x
            point.y = y
        return roi, polygon

    def fill_image(self, data: bytes, stamp: Time, frame_id: str,
                   grid: int | None = None) -> Image:
        """Fill the mono8 heatmap image (``grid``: its side now, if it changed); return it."""
        image = self.image
        if grid is not None:
            image.height = image.width = image.step = grid
        image.header.stamp = stamp
        image.header.frame_id = frame_id
        image.data = data
        return image


class LegacyOutputs:
    """The simple topics' publishers (``publish_legacy``), filled from :class:`LegacyMessages`."""

    def __init__(self, messages: LegacyMessages, publisher: Callable[[Any, str], Any]) -> None:
        """Create the publishers with ``publisher(message type, topic)``."""
        self._messages = messages
        self.publishers = [publisher(kind, topic) for kind, topic in (
            (Bool, 'object_detected'), (Float32, 'object_score'),
            (RegionOfInterest, 'object_bbox'), (PolygonStamped, 'object_bbox_stamped'))]

    def publish(self, detection: Detection, stamp: Time, frame_id: str) -> None:
        """Publish the flag, the score (if finite) and, when there is one, the box.

        A topic nobody subscribes to is skipped (its message would reach no one; the
        count is the middleware's matched subscriptions at this moment).
        """
        detected, score, roi, polygon = self.publishers
        messages = self._messages
        if detected.get_subscription_count():
            messages.detected.data = detection.detected
            detected.publish(messages.detected)
        if math.isfinite(detection.score) and score.get_subscription_count():
            messages.score.data = detection.score
            score.publish(messages.score)
        if detection.box is not None:
            want_roi, want_polygon = roi.get_subscription_count(), \
                polygon.get_subscription_count()
            if want_roi or want_polygon:
                roi_msg, polygon_msg = messages.fill_box(detection.box, stamp, frame_id)
                if want_roi:
                    roi.publish(roi_msg)
                if want_polygon:
                    polygon.publish(polygon_msg)
