"""The detector node tests' harness: a private context, the real node and a test node.

Shared by ``test_node.py``, ``test_node_goals.py`` and ``test_lifecycle.py``. Each harness
has its own ``rclpy.Context`` (domain id from the process id and a counter) and a unique
namespace; the test node publishes gaze (reliable, deep) and collects every output topic.
"""

from __future__ import annotations

import itertools
import os
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.detector_node import GazeObjectDetector
from geometry_msgs.msg import PointStamped, PolygonStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, RegionOfInterest
from std_msgs.msg import Bool, Float32

NS = 1_000_000_000
DEPTH = 5000
QOS = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
FRAME = 'scene_camera_test'
#: Reliable, deep gaze input (the standard QoS overrides; the node defaults to best effort).
GAZE_QOS = {'reliability': 'reliable', 'depth': DEPTH}
#: output key -> (topic, message type); detections only where vision_msgs imports.
#: The node's publishers of these are made deep too (their standard QoS overrides).
OUTPUTS = {'detected': ('object_detected', Bool), 'score': ('object_score', Float32),
           'roi': ('object_bbox', RegionOfInterest),
           'polygon': ('object_bbox_stamped', PolygonStamped),
           'image': ('gaze_heatmap', Image), 'diagnostics': ('/diagnostics', DiagnosticArray)}
_counter = itertools.count()


def gaze_qos_overrides(namespace: str, **policies: object) -> dict[str, object]:
    """Return the rclpy QoS override parameters of the node's gaze subscription."""
    return {f'qos_overrides.{namespace}/gaze.subscription.{policy}': value
            for policy, value in policies.items()}


def output_depth_overrides(namespace: str, depth: int = DEPTH) -> dict[str, object]:
    """Return the rclpy QoS override parameters that make the node's outputs ``depth`` deep."""
    topics = ['detections'] + [topic for topic, _ in OUTPUTS.values()
                               if not topic.startswith('/')]
    return {f'qos_overrides.{namespace}/{topic}.publisher.depth': depth for topic in topics}


class Harness:
    """A private context, the detector, and a test node that publishes and collects.

    ``params`` are the detector's parameter overrides; the harness adds reliable, deep gaze
    QoS (``gaze_qos``: policies for rclpy's QoS overrides; None: none), depth 5000 for the
    publishers (their QoS overrides) and, unless given, ``publish_legacy`` on (the tests
    read them),
    and ``fallback_model_path`` 'none': the tests of a 3D bundle test that bundle; the 2D
    fallback's own tests (test_node_fallback.py) pass it. A parameter given as None is
    left at the node's default.
    """

    def __init__(self, factory: Callable[..., object] = GazeObjectDetector,
                 gaze_qos: dict[str, object] | None = GAZE_QOS, **params: object) -> None:
        k = next(_counter)
        self.namespace = f'/test_node_{os.getpid()}_{k}'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=(os.getpid() * 7 + k) % 90 + 1)
        qos = {} if gaze_qos is None else gaze_qos_overrides(self.namespace, **gaze_qos)
        overrides = {**qos, **output_depth_overrides(self.namespace), 'publish_legacy': True,
                     'fallback_model_path': 'none', **params}
        try:
            self.detector = factory(
                context=self.context, namespace=self.namespace,
                parameter_overrides=[Parameter(n, value=v) for n, v in overrides.items()
                                     if v is not None])
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.legacy = self.detector.get_parameter('publish_legacy').value
        self.io = rclpy.create_node('tester', namespace=self.namespace, context=self.context)
        self.pub = self.io.create_publisher(PointStamped, 'gaze', QOS)
        self.sent = 0
        self.got: dict[str, list] = {key: [] for key in (*OUTPUTS, 'detections')}
        if conversions.VISION_MSGS:
            self.io.create_subscription(conversions.Detection2DArray, 'detections',
                                        self.got['detections'].append, QOS)
        for key, (topic, kind) in OUTPUTS.items():
            self.io.create_subscription(kind, topic, self.got[key].append, QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.detector)
        self.executor.add_node(self.io)
        if factory is GazeObjectDetector:
            self.wait_connected()

    def wait_connected(self) -> None:
        """Spin until the gaze and the first output topic are matched."""
        first = 'object_detected' if self.legacy else 'detections'
        self.spin_until(lambda: self.pub.get_subscription_count() > 0
                        and self.io.count_publishers(f'{self.namespace}/{first}'))

    def spin_until(self, condition: Callable[[], object], timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < end, 'timed out waiting for the node'
            self.executor.spin_once(timeout_sec=0.05)

    def publish(self, t_ns: np.ndarray, xyz: np.ndarray, frame_id: str = FRAME) -> None:
        msg = PointStamped()
        msg.header.frame_id = frame_id
        for t, (x, y, z) in zip(t_ns.tolist(), xyz.tolist()):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t), NS)
            msg.point.x, msg.point.y, msg.point.z = x, y, z
            self.pub.publish(msg)
            self.sent += 1

    def feed(self, t_ns: np.ndarray, xyz: np.ndarray, frame_id: str = FRAME) -> None:
        """Publish, then spin until the detector took every message and its outputs arrived."""
        self.publish(t_ns, xyz, frame_id)
        self.spin_until(lambda: self.detector.stats.received >= self.sent)
        online = self.detector.online
        self.spin_until(lambda: not self.legacy or (
            len(self.got['detected']) >= online.counts.evaluations
            and len(self.got['score']) >= online.counts.evaluations
            and len(self.got['polygon']) >= online.counts.detections - online.counts.bad_boxes))
        self.spin_until(lambda: not conversions.VISION_MSGS
                        or len(self.got['detections']) >= online.counts.evaluations)

    def wait_outputs(self, n: int) -> None:
        self.spin_until(lambda: len(self.got['detected']) >= n)
        # Boxes are published right after their Bool: let them (and scores) arrive too.
        want = sum(m.data for m in self.got['detected'])
        self.spin_until(lambda: len(self.got['polygon']) >= want
                        and len(self.got['roi']) >= want)

    def set_parameters(self, **values: object) -> list:
        client = AsyncParameterClient(self.io, f'{self.namespace}/gaze_object_detector')
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter(n, value=v) for n, v in values.items()])
        self.spin_until(future.done)
        return future.result().results

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.detector.destroy_node()
        self.io.destroy_node()
        rclpy.try_shutdown(context=self.context)
