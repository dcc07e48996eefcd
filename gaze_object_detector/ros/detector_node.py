"""The detector node: a live gaze stream in, "looking at an object, here is its box" out.

It subscribes ``gaze`` (geometry_msgs/PointStamped: scene pixels x, y, depth z in metres or
NaN) and feeds every sample to an :class:`~gaze_object_detector.core.detector.OnlineDetector`
(window, time checks, schedule in message time, model, box clamp). Per evaluation it
publishes ``detections`` (vision_msgs/Detection2DArray stamped with the newest gaze sample
and the input frame_id: empty, or one detection with the box in pixels and the score); with
``publish_legacy`` also the simple topics
(:class:`~gaze_object_detector.ros.conversions.LegacyOutputs`). vision_msgs is a dependency
of the package (package.xml): without it the node starts only with ``publish_legacy`` on
(then the simple topics are its output; one error says so otherwise);
``gaze_heatmap`` (mono8) only while ``publish_heatmap``; ``/diagnostics`` from a 1 Hz
steady-clock timer. :class:`DetectorLogic` is all of that; :class:`GazeObjectDetector`
runs it as a plain node, ``lifecycle_detector`` as a managed node (one step a transition).

Time is the messages' stamps: bag replay at any rate and ``use_sim_time`` give the same
detections. The node respects the user's ROS environment (``ROS_DOMAIN_ID``, ...).
"""

from __future__ import annotations

import sys
import time
from typing import Any, cast, TYPE_CHECKING

from gaze_object_detector.core.bundle import Bundle, load_bundle
from gaze_object_detector.core.depth_fallback import DepthFallback, load_fallback
from gaze_object_detector.core.detection import Detection, Outcome
from gaze_object_detector.core.detector import (check_resolution, DEFAULT_RATE_HZ,
                                                MAX_RATE_HZ, MIN_RATE_HZ, NS_PER_S,
                                                OnlineDetector, OPERATING, schedule_problem)
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
from gaze_object_detector.core.strings import frame_id_problem, MAX_FRAME_ID_CHARS
from gaze_object_detector.resources import (bundle_for, DEFAULT_RESOLUTION, fallback_bundle_for,
                                            NO_FALLBACK, TRACKER_DIMS)
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.conversions import LegacyMessages, stamp_ns, Time
from gaze_object_detector.ros.diagnostics import DetectorDiagnostics, NodeStats, Timeline
from gaze_object_detector.ros.drain import DRAIN_MAX, QueuedMessages
from gaze_object_detector.ros.harness import run_node
from gaze_object_detector.ros.parameters import (declare_parameter, qos_override_problem,
                                                 validate_changes)
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import (EventHandler, QoSSubscriptionEventType,
                                 SubscriptionEventCallbacks)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription
from sensor_msgs.msg import Image
from std_srvs.srv import SetBool, Trigger

NODE_NAME = 'gaze_object_detector'
__all__ = ['DetectorLogic', 'GazeObjectDetector', 'main', 'NODE_NAME']
_SCHEDULE = ('eval_rate_hz', 'min_fill', 'reset_gap_s', 'expected_rate_hz')
_RUNTIME = (*_SCHEDULE, 'publish_heatmap', 'enabled')
#: History depth of the gaze subscription and the publishers before rclpy's QoS overrides
#: (``qos_overrides.<topic>.subscription.depth`` / ``.publisher.depth``).
QOS_DEPTH = 10

if TYPE_CHECKING:   # the mixin is always combined with a Node (Node or LifecycleNode)
    _NodeBase = Node
else:
    _NodeBase = object


class DetectorLogic(_NodeBase):
    """The parameters, interfaces and callbacks of the detector (mixed into a Node).

    The steps, in order: :meth:`_declare_settings` (parameters that need no bundle),
    :meth:`_load` (the bundle, its parameters, the online detector), :meth:`_create_outputs`
    (publishers, ``~/enable``, the diagnostics timer), :meth:`_subscribe`; and back:
    :meth:`_unsubscribe`, :meth:`_destroy_outputs`, :meth:`_unload`.
    """

    bundle: Bundle | None
    online: OnlineDetector | DepthFallback | None
    config: FeatureConfig
    #: The window in use at load time (the 3D one where a fallback watches the depth).
    heatmap: SlidingHeatmap | None
    _gaze_sub: Subscription | None = None
    #: The 3D bundle's detector with its 2D sibling's (None: a 2D bundle, or no fallback).
    fallback: DepthFallback | None = None

    # ------------------------------------------------------------------ parameters

    def _declare(self, name: str, default: Any, description: str, read_only: bool = False,
                 low: float | None = None, high: float | None = None) -> Any:
        """Declare one parameter with its descriptor; return its value (declared: current)."""
        if self.has_parameter(name):
            return self.get_parameter(name).value
        return declare_parameter(self, name, default, description, read_only, low,
                                 high)

    def _declare_settings(self) -> None:
        """Declare the parameters that need no bundle; register the set callbacks."""
        self.bundle = self.online = None
        self._declare_model_choice()
        self.eval_rate_hz = self._declare(
            'eval_rate_hz', 0.0, 'evaluations per second of gaze-message time; 0 = every '
            'sample, else at least 0.001', False, 0.0, 10000.0)
        self.min_fill = self._declare(
            'min_fill', 1.0, 'minimum filled share of the window before evaluating', False,
            0.0, 1.0)
        self.reset_gap_s = self._declare(
            'reset_gap_s', 0.0, 'a gap (or backwards jump) in message time longer than this '
            'resets the window; 0 = the window length, else at least 5 sample periods '
            '(5 / expected_rate_hz)', False, 0.0, 3600.0)
        self.expected_rate_hz = self._declare(
            'expected_rate_hz', DEFAULT_RATE_HZ, "the tracker's nominal gaze rate: "
            'diagnostics compare the input rate and the stamps with it (mean timing, so a '
            "tracker's uneven spacing is not missing samples)", False, MIN_RATE_HZ,
            MAX_RATE_HZ)
        self.threshold = self._declare('threshold', -1.0, 'detected = score > threshold (in '
                                       "[0, 1]); -1 or NaN = the bundle's stored threshold")
        self.publish_legacy = self._declare(
            'publish_legacy', False, 'also publish object_detected, object_score, object_bbox '
            'and object_bbox_stamped (std_msgs / geometry_msgs; without vision_msgs installed '
            'the only outputs, and required)', read_only=True)
        self.publish_heatmap = self._declare(
            'publish_heatmap', False, 'publish the window as a mono8 image on gaze_heatmap '
            '(the topic exists only while this is true)')
        self.enabled = self._declare(
            'enabled', True, 'evaluate and publish (the window keeps filling when off)')
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    def _declare_model_choice(self) -> None:
        self._path = self._declare('model_path', '', "bundle (.npz); '' = the shipped bundle "
                                   'of the camera (image_width x image_height, model_dims)',
                                   True)
        self._dims = self._declare('model_dims', TRACKER_DIMS, "with model_path '': 0 = what "
                                   "the camera's tracker gives (Pupil Invisible 2D; Neon, "
                                   'Pupil Core 3D), 2 or 3 forces', True, 0, 3)
        self._fallback_path = self._declare(
            'fallback_model_path', '', 'with a 3D bundle: the 2D bundle that answers while the '
            "gaze has no usable depth (none, or constant); '' = the shipped 2D bundle of the "
            f"3D bundle's camera, '{NO_FALLBACK}' = no fallback (samples without depth are "
            'dropped)', True)
        self._models_dir = self._declare('models_dir', '', "with model_path '': folder of "
                                         "the camera bundles ('' = shipped)", True)
        self._allow = self._declare('allow_resolution_mismatch', False, 'accept a bundle of '
                                    'another resolution (gaze binned relative to the image; '
                                    'warns)', True)

    def _load(self) -> None:
        """Load and check the bundle, declare its parameters, make the online detector.

        Raises:
            GazeDetectorError: A bad schedule, or a missing, corrupt or incompatible bundle
                (BundleError); nothing is kept.
        """
        problem = schedule_problem(self.eval_rate_hz, self.min_fill, self.reset_gap_s,
                                   self.expected_rate_hz)
        if problem is not None:
            raise GazeDetectorError(f'parameter {problem}')
        bundle = load_bundle(self._path) if self._path else None
        size = DEFAULT_RESOLUTION if bundle is None else (bundle.config.width,
                                                          bundle.config.height)
        self.width = self._declare(
            'image_width', size[0], "scene image width in pixels (default: the bundle's; with "
            "model_path '' 1088); gaze is binned, boxes scaled relative to it", True, 1, 65535)
        self.height = self._declare('image_height', size[1], 'scene image height (default: '
                                    "the bundle's; with model_path '' 1080)", True, 1, 65535)
        self.model_path = self._path or str(bundle_for(self.width, self.height, self._dims,
                                                       self._models_dir or None))
        bundle = bundle or load_bundle(self.model_path)
        mismatch = check_resolution(bundle.config, self.width, self.height, self._allow,
                                    self.model_path)
        flt = bundle.flag_filter
        self.min_on_s = self._declare('min_on_s', flt['min_on_s'], 'flag filter: s the raw '
                                      'flag must hold True to turn the flag on', False, 0, 3600)
        self.min_off_s = self._declare('min_off_s', flt['min_off_s'], 'flag filter: s the raw '
                                       'flag must hold False to turn it off', False, 0, 3600)
        primary = self._detector(bundle)
        online: OnlineDetector | DepthFallback = primary
        fallback_path = None if bundle.config.dims == 2 else fallback_bundle_for(
            self._fallback_path, bundle.config.width, bundle.config.height,
            self._models_dir or None)
        fallback = load_fallback(bundle, fallback_path)
        if fallback is not None:
            online = DepthFallback(primary, self._detector(fallback))
            self.fallback_path = str(fallback_path)
        online.set_operating(self.threshold, self.min_on_s, self.min_off_s)
        online.enabled = self.enabled
        if mismatch:
            self.get_logger().warning(mismatch)
        self.bundle, self.online = bundle, online
        self.fallback = online if isinstance(online, DepthFallback) else None
        self._switches = 0
        self.config, self.heatmap = online.config, online.heatmap
        meta = bundle.metadata
        methods = '+'.join(str(meta.get(role, {}).get('method', '?'))
                           for role in ('classifier', 'regressor'))
        self.model_summary = f'{methods}, {bundle.config.describe()}'

    def _detector(self, bundle: Bundle) -> OnlineDetector:
        """Return an online detector of ``bundle`` on the node's image size and schedule."""
        return OnlineDetector(
            bundle, width=self.width, height=self.height, eval_rate_hz=self.eval_rate_hz,
            min_fill=self.min_fill, reset_gap_s=self.reset_gap_s,
            expected_rate_hz=self.expected_rate_hz)

    def _loaded(self) -> OnlineDetector | DepthFallback:
        """Return the online detector (between :meth:`_load` and :meth:`_unload`)."""
        if self.online is None:
            raise RuntimeError('the detector has no bundle loaded')
        return self.online

    def _unload(self) -> None:
        """Free the bundle and the online detector (the parameters stay declared)."""
        self.bundle = self.online = self.fallback = None
        self.heatmap = None

    # ------------------------------------------------------------------ interfaces

    def _publisher(self, kind: Any, topic: str, qos: QoSProfile | int, **options: Any) -> Any:
        """Create one output publisher (the managed node makes lifecycle publishers)."""
        return self.create_publisher(kind, topic, qos, **options)

    def _output(self, kind: Any, topic: str) -> Any:
        """Create one output topic: reliable, depth 10, rclpy's QoS overrides on top.

        Raises:
            GazeDetectorError: a malformed QoS override of ``topic``, named with what is
                allowed.
        """
        problem = qos_override_problem(self, topic=topic, entity='publisher')
        if problem is not None:
            raise GazeDetectorError(problem)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        try:
            return self._publisher(
                kind, topic, qos,
                qos_overriding_options=QoSOverridingOptions.with_default_policies())
        except RuntimeError as err:   # rclpy's own message
            raise GazeDetectorError(str(qos_override_problem(
                self, err, topic=topic, entity='publisher'))) from None

    def _destroy_publisher(self, publisher: Any) -> None:
        self.destroy_publisher(publisher)

    def _create_outputs(self) -> None:
        """Create the publishers, the services and the diagnostics timer.

        Raises:
            GazeDetectorError: vision_msgs is missing and ``publish_legacy`` off (the node
                would publish nothing), or a malformed QoS override of an output.
        """
        if not (conversions.VISION_MSGS or self.publish_legacy):
            raise GazeDetectorError(
                'vision_msgs is not installed, so detections (vision_msgs/Detection2DArray) '
                'cannot be published: install ros-jazzy-vision-msgs, or set '
                'publish_legacy:=true for the std_msgs / geometry_msgs topics')
        log = self.get_logger()
        self.stats = NodeStats()
        self._timeline = Timeline(self.expected_rate_hz)
        self._frame_id = ''
        self._legacy = LegacyMessages(self.config.grid)
        self._pub_detections: Any = None
        self._pubs: list[Any] = []
        if conversions.VISION_MSGS:
            self._detection_msgs = conversions.DetectionMessages()
            self._pub_detections = self._output(conversions.Detection2DArray, 'detections')
            self._pubs.append(self._pub_detections)
        else:   # publish_legacy is on (checked above)
            log.info('vision_msgs is not installed: the outputs are the publish_legacy topics '
                     '(install ros-jazzy-vision-msgs for detections)')
        self._legacy_out = conversions.LegacyOutputs(
            self._legacy, self._output) \
            if self.publish_legacy else None
        if self._legacy_out is not None:
            self._pubs += self._legacy_out.publishers
        self._pub_image: Any = None
        self._heatmap_publisher(self.publish_heatmap)
        self._pub_diag = self._publisher(conversions.DiagnosticArray, '/diagnostics', 10)
        self._pubs.append(self._pub_diag)
        self._enable_srv = self.create_service(SetBool, '~/enable', self._on_enable)
        self._reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self._diagnostics = DetectorDiagnostics(
            f'{self.get_fully_qualified_name()}: gaze object detector',
            self.stats, self._loaded().counts)
        self._last_input_wall: float | None = None
        self.lost_event_registered = False   # until _subscribe (the managed node: activate)
        self._diag_timer = self.create_timer(
            1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _heatmap_publisher(self, on: bool) -> None:
        """Create ``gaze_heatmap`` when turned on, destroy it when turned off."""
        if on and self._pub_image is None:
            self._pub_image = self._output(Image, 'gaze_heatmap')
        elif not on and self._pub_image is not None:
            self._destroy_publisher(self._pub_image)
            self._pub_image = None

    def _destroy_outputs(self) -> None:
        """Destroy what :meth:`_create_outputs` made."""
        self._heatmap_publisher(False)
        for pub in self._pubs:
            self._destroy_publisher(pub)
        self._pubs = []
        self._pub_detections = None
        self.destroy_service(self._enable_srv)
        self.destroy_service(self._reset_srv)
        self.destroy_timer(self._diag_timer)

    def _subscribe(self) -> None:
        """Subscribe ``gaze``: best effort, depth 10, rclpy's QoS overrides on top.

        Raises:
            GazeDetectorError: a standard QoS override of ``gaze`` that rclpy rejects, named
                with its value and what is allowed.
        """
        problem = qos_override_problem(self)
        if problem is not None:
            raise GazeDetectorError(problem)
        events = SubscriptionEventCallbacks(message_lost=self._on_lost)
        try:
            self._gaze_sub = self.create_subscription(
                PointStamped, 'gaze', self._on_gaze_queue,
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                           reliability=ReliabilityPolicy.BEST_EFFORT),
                event_callbacks=events,
                qos_overriding_options=QoSOverridingOptions.with_default_policies())
        except RuntimeError as err:   # rclpy's own message, or RCLError 'invalid allocator'
            raise GazeDetectorError(str(qos_override_problem(self, err))) from None
        self._queued = QueuedMessages(self._gaze_sub, PointStamped, lambda why: self.get_logger(
        ).warning(f'gaze fast path off, plain rclpy from now on ({why})'))
        lost_event = QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST
        # rclpy annotates event_handlers as one EventHandler; it is the list of them.
        handlers = cast(list[EventHandler], self._gaze_sub.event_handlers)
        self.lost_event_registered = any(handler.event_type == lost_event
                                         for handler in handlers)
        qos = self._gaze_sub.qos_profile
        self.get_logger().info(
            f'model {self.model_path} ({self.model_summary}); gaze QoS '
            f'{qos.reliability.name.lower()}, depth {qos.depth}')
        if self.fallback is not None:
            self.get_logger().info(
                f'the model is 3D: while the gaze has no usable depth (none, or a constant '
                f'one) the 2D bundle {self.fallback_path} answers; now: '
                f'{self.fallback.watch.reason}')

    def _unsubscribe(self) -> None:
        if self._gaze_sub is not None:
            self.destroy_subscription(self._gaze_sub)
        self._gaze_sub = None

    # ------------------------------------------------------------------ parameters

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        return validate_changes({name: getattr(self, name) for name in _SCHEDULE}, params)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        mine = [param for param in params if param.name in _RUNTIME + OPERATING]
        for param in mine:
            setattr(self, param.name, param.value)
        online = self.online
        if online is None or not mine:   # not configured (taken at configure), or rclpy's
            return                       # QoS override parameters, declared by a publisher
        online.configure(**{name: getattr(self, name) for name in _SCHEDULE})
        online.enabled = self.enabled
        online.set_operating(self.threshold, self.min_on_s, self.min_off_s)
        self._heatmap_publisher(self.publish_heatmap)
        self._timeline.rate_hz = self.expected_rate_hz

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        """Empty the window and forget the last sample's time (a new recording starts)."""
        online = self.online
        response.success = online is not None
        if online is not None:
            # a window reset keeps the depth watch
            for detector in ((online.primary, online.fallback)
                             if isinstance(online, DepthFallback) else (online,)):
                detector.reset()
            self.get_logger().info(f'window reset on request ({online.counts.resets} so far)')
        response.message = 'window reset' if online is not None else 'no model loaded'
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        result = self.set_parameters([Parameter('enabled', value=bool(request.data))])[0]
        response.success = result.successful
        response.message = ('enabled' if request.data else 'disabled') if result.successful \
            else result.reason
        return response

    # ------------------------------------------------------------------ input

    def _on_gaze_queue(self, msg: PointStamped) -> None:
        """Handle ``msg`` and the gaze messages queued behind it (ros/drain.py)."""
        self._on_gaze(msg)
        for _ in range(DRAIN_MAX):
            queued = self._queued.take()
            if queued is None:
                return
            self._on_gaze(queued)

    def _on_gaze(self, msg: PointStamped) -> None:
        start = time.perf_counter()
        stats = self.stats
        stats.received += 1
        self._last_input_wall = time.monotonic()
        online = self.online
        if online is None:
            return
        try:
            header = msg.header
            stamp = header.stamp
            t = stamp_ns(stamp)
            if t is None:
                stats.malformed += 1
                self.get_logger().warning(
                    f'gaze stamp with nanosec={stamp.nanosec} (must be < 1e9) dropped',
                    throttle_duration_sec=5.0)
                return
            if len(header.frame_id) > MAX_FRAME_ID_CHARS:   # core.strings' rule
                stats.malformed += 1
                self.get_logger().warning(f'gaze dropped: {frame_id_problem(header.frame_id)}',
                                          throttle_duration_sec=5.0)
                return
            if t == 0:
                self._count_unstamped()
            point = msg.point
            pushed = online.push(t, point.x, point.y, point.z)
            detection = pushed.detection
            if detection is not None:   # first the answer, then the book-keeping
                self._publish(detection, stamp, header.frame_id)
            self._timeline.add(t, online.gap_ns)
            if pushed.jump_ns:
                self._log_reset(pushed.jump_ns)
            if self.fallback is not None and self.fallback.watch.switches != self._switches:
                self._log_switch()
            if detection is None:
                if pushed.outcome is Outcome.NO_DEPTH and self.fallback is None:
                    self.get_logger().warning(
                        'gaze without depth (z NaN) is dropped: the model is 3D and '
                        f"fallback_model_path is '{NO_FALLBACK}'; for a tracker without depth "
                        "use a 2D bundle (model_dims:=2) or fallback_model_path:=''",
                        throttle_duration_sec=30.0)
                return
            self._frame_id = header.frame_id
            elapsed = time.perf_counter() - start
            stats.latency_sum_s += elapsed
            if elapsed > stats.latency_max_s:
                stats.latency_max_s = elapsed
        except Exception as err:  # noqa: B902 - a bad message must never stop spinning
            stats.malformed += 1
            self.get_logger().error(
                f'gaze sample not processed: {type(err).__name__}: {err}',
                throttle_duration_sec=5.0)

    def _log_switch(self) -> None:
        """Say once per switch which bundle answers now, and why."""
        fallback = self.fallback
        assert fallback is not None
        self._switches = fallback.watch.switches
        which = (f'the 2D bundle {self.fallback_path} answers' if fallback.using_fallback
                 else f'the 3D bundle {self.model_path} answers again')
        self.get_logger().info(f'{which}: {fallback.watch.reason} ({fallback.fallback_windows} '
                               'windows answered by the 2D fallback so far)')

    def _count_unstamped(self) -> None:
        self.stats.unstamped += 1
        if self.stats.unstamped == 1:   # once; /diagnostics counts them
            self.get_logger().warning(
                "gaze stamped 0 (publisher without 'stamp: now'?): the window's time checks "
                "and schedule use the stamps; counted in /diagnostics 'unstamped samples'")

    def _log_reset(self, jump: int) -> None:
        online = self.online
        assert online is not None
        what = 'went backwards' if jump < 0 else 'jumped forward'
        self.get_logger().warning(
            f'gaze time {what} by {abs(jump) / NS_PER_S:.3f} s (limit '
            f'{online.gap_ns / NS_PER_S:g} s): window reset ({online.counts.resets} so far)',
            throttle_duration_sec=10.0)

    def _on_lost(self, status: object) -> None:
        self.stats.lost += int(getattr(status, 'total_count_change', 0))
        self.get_logger().warning(
            f'gaze messages lost in transport ({self.stats.lost} so far)',
            throttle_duration_sec=10.0)

    # ------------------------------------------------------------------ output

    def _publish(self, detection: Detection, stamp: Time, frame_id: str) -> None:
        """Publish one evaluation: ``detections`` and, if enabled, the legacy topics."""
        if self._pub_detections is not None:
            self._pub_detections.publish(self._detection_msgs.fill(detection, stamp, frame_id))
        if detection.detected and detection.box is None:
            self.get_logger().warning(
                'model returned a non-finite box; not published', throttle_duration_sec=5.0)
        if self._legacy_out is not None:
            self._legacy_out.publish(detection, stamp, frame_id)
        image = self._pub_image
        if image is not None:
            heatmap = self._loaded().heatmap   # the window in use (3D, or the 2D fallback's)
            image.publish(self._legacy.fill_image(heatmap.image().tobytes(), stamp, frame_id,
                                                  heatmap.config.grid))

    def fallback_info(self) -> dict[str, str]:
        """Return the depth fallback's diagnostics: the bundle in use, why, and its count."""
        if self.fallback is None:
            return {'depth fallback': 'off (a 2D bundle)' if self.bundle is None or
                    self.bundle.config.dims == 2 else f"off (fallback_model_path '{NO_FALLBACK}')"}
        return {'fallback model': self.fallback_path, **self.fallback.fallback_values()}

    def _outputs_flow(self) -> bool:
        """Whether outputs are published now (always; the managed node: only while active)."""
        return True

    def _publish_diagnostics(self) -> None:
        """Publish rates, drops, latency and the model on /diagnostics (steady timer)."""
        online = self.online
        if online is None or not self._outputs_flow():
            return
        info = {'window fill': f'{online.heatmap.fill:.3f}', 'model': self.model_path,
                'model features': self.model_summary, 'enabled': self.enabled,
                **self.fallback_info(),
                'detections topic': 'on' if self._pub_detections is not None else
                                    'off (vision_msgs not installed)',
                **online.operating_values()}
        status = self._diagnostics.status(
            time.monotonic(), self.stats, online.counts, info, enabled=self.enabled,
            expected_rate_hz=self.expected_rate_hz, lost_reported=self.lost_event_registered,
            last_input=self._last_input_wall, hardware_id=self._frame_id,
            missing=self._timeline.missing)
        self._pub_diag.publish(self._diagnostics.array(status, self.get_clock().now().to_msg()))


class GazeObjectDetector(DetectorLogic, Node):
    """ROS 2 node that detects looked-at objects and their boxes from gaze alone."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, load the model bundle, create the ROS interfaces.

        Keyword arguments go to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides``, ...).

        Raises:
            BundleError: The model bundle is missing, corrupt or incompatible (the node is
                destroyed before the error propagates).
        """
        Node.__init__(self, NODE_NAME, **kwargs)
        try:
            self._declare_settings()
            self._load()
            self._create_outputs()
        except GazeDetectorError:
            self.destroy_node()
            raise
        self._subscribe()


def main(args: list[str] | None = None) -> int:
    """Run the detector node until interrupted; return the exit code (1: bad bundle)."""
    return run_node(GazeObjectDetector, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
