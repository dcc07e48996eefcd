"""The floor of ``bench node``: a bare rclpy echo node (child process).

``python -m gaze_object_detector.bench.echo [--reliable] [--depth N] --ros-args ...``
answers each ``gaze`` PointStamped with the answer message of
:func:`~gaze_object_detector.bench.node.answer_kind` carrying its header, and nothing else.
"""

from __future__ import annotations

import sys

from gaze_object_detector.bench.node import answer_kind


def main(argv: list[str]) -> int:
    """Child process: the bare echo node (PointStamped header -> the answer message)."""
    import rclpy
    from geometry_msgs.msg import Point32, PointStamped, PolygonStamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from gaze_object_detector.core.detection import Detection
    from gaze_object_detector.ros.conversions import DetectionMessages

    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    depth = int(own[own.index('--depth') + 1]) if '--depth' in own else 10
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE
                     if '--reliable' in own else ReliabilityPolicy.BEST_EFFORT)
    rclpy.init(args=argv)
    node = rclpy.create_node('bench_echo')
    answer, topic, stamped = answer_kind()
    pub = node.create_publisher(answer, topic, qos)
    if stamped:   # a one-detection array, the input's header copied in
        messages = DetectionMessages()
        found = Detection(0, 0, True, 0.9, (10.0, 20.0, 30.0, 40.0), 1)

        def on_gaze(msg: PointStamped) -> None:
            pub.publish(messages.fill(found, msg.header.stamp, msg.header.frame_id))
    else:
        out = PolygonStamped()
        out.polygon.points = [Point32() for _ in range(4)]

        def on_gaze(msg: PointStamped) -> None:
            out.header = msg.header
            pub.publish(out)

    node.create_subscription(PointStamped, 'gaze', on_gaze, qos)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
