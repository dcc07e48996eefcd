"""The demo: the detector node fed by a bag replay over real DDS, scored against ground truth.

:func:`run_demo` starts
:class:`~gaze_object_detector.ros.detector_node.GazeObjectDetector` in a private rclpy
context (its own executor thread) and replays each bag with a
:class:`~gaze_object_detector.ros.bag_player.BagPlayer` from a second context on the same
domain id, so every message crosses DDS on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE``
defaults to ``LOCALHOST`` for the run; the user's value wins). The replay -> node link is
reliable with a deep queue, and the demo checks that every gaze sample reached the node.

What is scored is what the node published, as received by a listener node, paired with
its window **by stamp** (the newest gaze sample of the window):

- with ``vision_msgs`` installed, ``detections`` (Detection2DArray): one per evaluation,
  empty or with the box;
- without it, ``gaze_heatmap`` (Image, turned on here) marks each evaluation's stamp and
  ``object_bbox_stamped`` (PolygonStamped, same stamp) a detection and its box.

The flag scored is the published one (after the node's flag filter). The raw scores come
from ``object_score`` (Float32, one per evaluation, no stamp: paired by order on the
reliable link) and are checked against the score of every stamped ``Detection2D``; any
disagreement or a missing score leaves the ROC AUC undefined (NaN) and says why.

Ground truth is what the replay published on ``/gaze_object/ground_truth/*``, decoded from
the bytes sent. Matching: each ground-truth scene frame (time f) takes the latest
evaluation of the same recording whose stamp <= f; frames before the node's first
evaluation of a recording (window still filling) are not evaluated. Latency runs from
publishing a gaze sample to receiving the evaluation stamped with it.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
import threading
import time
from typing import Any, TYPE_CHECKING

from gaze_object_detector.bags import format as bag
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.resources import default_sample_bags
from gaze_object_detector.ros import bag_player, conversions
from gaze_object_detector.ros.demo_result import DemoResult, match_frames, plot_result, write_json
from gaze_object_detector.ros.harness import default_domain_id, localhost_by_default, wait_until
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.ros.detector_node import GazeObjectDetector
    from geometry_msgs.msg import PolygonStamped
    from rclpy.executors import Executor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image
    from std_msgs.msg import Float32

__all__ = ['DemoResult', 'default_domain_id', 'match_frames', 'pair_scores', 'plot_result',
           'run_demo', 'write_json']

#: Queue depth of the replay -> node link and of the node's outputs in the demo.
DEMO_DEPTH = 20000
#: The node's outputs the demo reads (deep publishers: nothing overwritten before read).
OUTPUT_TOPICS = ('detections', 'object_score', 'gaze_heatmap', 'object_bbox_stamped')


class _Listener:
    """The demo's subscriber of the node's outputs: one ``(wall ns, stamp)`` per evaluation.

    ``evals`` and ``boxes`` (stamp -> corners x1, y1, x2, y2 of a detection) are appended
    as messages arrive, from ``detections`` or, without vision_msgs, from ``gaze_heatmap``
    and ``object_bbox_stamped``.
    """

    def __init__(self, node: Node) -> None:
        from geometry_msgs.msg import PolygonStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image
        from std_msgs.msg import Float32

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEMO_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.evals: list[tuple[int, int]] = []
        self.boxes: list[tuple[int, tuple[float, float, float, float]]] = []
        self.scores: list[float] = []  # object_score, in order
        self.hypotheses: list[tuple[int, float]] = []  # (stamp, score) of each Detection2D
        node.create_subscription(Float32, 'object_score', self._on_score, qos)
        if conversions.VISION_MSGS:
            self.topics: tuple[str, ...] = ('/detections', '/object_score')
            node.create_subscription(conversions.Detection2DArray, 'detections',
                                     self._on_detections, qos)
        else:
            self.topics = ('/gaze_heatmap', '/object_bbox_stamped', '/object_score')
            node.create_subscription(Image, 'gaze_heatmap', self._on_image, qos)
            node.create_subscription(PolygonStamped, 'object_bbox_stamped', self._on_box, qos)

    def _on_score(self, msg: Float32) -> None:
        self.scores.append(float(msg.data))

    def _on_detections(self, msg: Any) -> None:
        wall = time.perf_counter_ns()
        t, _, detected, score, box = conversions.detection_from_array(msg)
        if detected and box is not None:
            self.boxes.append((t, box))
            self.hypotheses.append((t, score))
        self.evals.append((wall, t))

    def _on_image(self, msg: Image) -> None:
        wall = time.perf_counter_ns()
        self.evals.append((wall, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))

    def _on_box(self, msg: PolygonStamped) -> None:
        p = msg.polygon.points
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.boxes.append((t, (p[0].x, p[0].y, p[2].x, p[2].y)))


def _drain(node: GazeObjectDetector, listener: _Listener, published: int,
           stall_s: float = 5.0) -> None:
    """Wait until the node got every gaze sample and its outputs all arrived (or stall)."""
    online = node.online
    if online is None:
        raise GazeDetectorError('demo: the detector node has no bundle loaded')
    last, last_change = None, time.monotonic()
    while True:
        counts = online.counts
        n_eval = counts.evaluations
        state = (node.stats.received, n_eval, len(listener.evals), len(listener.boxes),
                 len(listener.scores))
        if state[0] >= published and state[2] == n_eval and state[4] >= n_eval and \
                len(listener.boxes) >= counts.detections - counts.bad_boxes:
            return
        if state != last:
            last, last_change = state, time.monotonic()
        elif time.monotonic() - last_change > stall_s:
            return  # nothing moves any more: the summary shows what is missing
        time.sleep(0.01)


class _Truth:
    """Ground truth and gaze publish times, taken from what the replay publishes."""

    def __init__(self) -> None:
        from geometry_msgs.msg import PolygonStamped
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Bool

        self._des, self._bool, self._poly = deserialize_message, Bool, PolygonStamped
        self.frames: list[tuple[int, int, bool]] = []
        self.boxes: dict[tuple[int, int], tuple[float, float, float, float]] = {}
        self.gaze_wall: dict[tuple[int, int], int] = {}
        self.gaze = 0
        self.k = 0

    def on_publish(self, topic: str, t: int, raw: bytes, wall: int) -> None:
        if topic == bag.GAZE_TOPIC:
            self.gaze += 1
            self.gaze_wall[(self.k, bag.header_stamp_ns(raw))] = wall
        elif topic == bag.GT_DETECTED_TOPIC:
            self.frames.append((self.k, t, bool(self._des(raw, self._bool).data)))
        elif topic == bag.GT_BBOX_TOPIC:
            msg = self._des(raw, self._poly)
            p = msg.polygon.points
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self.boxes[(self.k, stamp)] = (p[0].x, p[0].y, p[2].x, p[2].y)


def _node_parameters(model: Path | None, eval_rate_hz: float,
                     infos: list[dict[str, Any] | None], more: dict[str, Any]
                     ) -> list[Parameter]:
    from rclpy.parameter import Parameter

    params = [Parameter('model_path', value=str(model) if model else ''),
              Parameter('eval_rate_hz', value=float(eval_rate_hz)),
              Parameter('publish_legacy', value=True),  # object_score: the raw scores
              Parameter('publish_heatmap', value=not conversions.VISION_MSGS)]
    # rclpy's standard QoS overrides: reliable, deep gaze in; deep outputs.
    deep: dict[str, str | int] = {'depth': DEMO_DEPTH}
    overrides: list[tuple[str, str, dict[str, str | int]]] = [
        ('gaze', 'subscription', {'reliability': 'reliable', 'depth': DEMO_DEPTH}),
        *((t, 'publisher', deep) for t in OUTPUT_TOPICS)]
    params += [Parameter(f'qos_overrides./{topic}.{entity}.{policy}', value=value)
               for topic, entity, policies in overrides for policy, value in policies.items()]
    sizes = {(i['width'], i['height']) for i in infos if i}
    if len(sizes) > 1:
        raise GazeDetectorError(f'demo: the bags have different scene resolutions {sizes}; '
                                'run the demo on one resolution at a time')
    if sizes:
        width, height = sizes.pop()
        params += [Parameter('image_width', value=int(width)),
                   Parameter('image_height', value=int(height))]
    return params + [Parameter(name, value=value) for name, value in more.items()]


def _progress_line(k: int, n: int, name: str, done: float, listener: _Listener,
                   truth: _Truth, wall0: int, bag_s: float) -> str:
    m = len(listener.evals)
    frames = [(t, d) for kk, t, d in truth.frames if kk == k]
    acc = ''
    if m and frames:
        stamps = np.asarray([t for _, t in listener.evals[:m]], np.int64)
        boxed = {t for t, _ in listener.boxes}
        det = np.array([t in boxed for t in stamps.tolist()])
        ft = np.array([t for t, _ in frames], np.int64)
        idx = match_frames(stamps, ft)
        ok = (idx >= 0) & (ft <= stamps[-1])
        if ok.any():
            acc = f' | accuracy so far {np.mean(det[idx[ok]] == np.array(frames)[ok, 1]):.3f}'
    speed = bag_s / max((time.perf_counter_ns() - wall0) / 1e9, 1e-9)
    return (f'\rdemo [{k + 1}/{n}] {name} {100 * done:5.1f}% | {m} '
            f'evaluations{acc} | {speed:.1f}x real time   ')


def run_demo(bags: list[Path] | Path | None = None, model: Path | None = None,
             rate: float = 10.0, eval_rate_hz: float = 30.0, domain_id: int | None = None,
             progress: bool = True, timeout_s: float = 30.0,
             node_params: dict[str, Any] | None = None) -> DemoResult:
    """Replay bags into a real detector node over DDS and score what it publishes.

    Args:
        bags: Bag folders or folders of bags (default: :func:`default_sample_bags`).
        model: Model bundle (default: the node's, i.e. the shipped bundle).
        rate: Replay speed factor.
        eval_rate_hz: The node's ``eval_rate_hz`` (0: every gaze sample).
        domain_id: ROS domain id (default: :func:`default_domain_id`).
        progress: Print a progress line on stderr.
        timeout_s: How long to wait for DDS discovery.
        node_params: More node parameters (e.g. ``threshold``, ``min_on_s``, ``min_off_s``).

    Raises:
        GazeDetectorError: bad bag, bad bundle (BundleError), DDS discovery failure.
    """
    if not rate > 0:
        raise GazeDetectorError(f'demo: rate must be > 0, got {rate!r}')
    localhost_by_default()
    sources = [default_sample_bags()] if bags is None else (
        [bags] if isinstance(bags, (str, Path)) else list(bags))
    paths = [p for source in sources for p in bag.find_bags(source)]
    infos = [bag.bag_recording_info(p) for p in paths]
    params = _node_parameters(model, eval_rate_hz, infos, node_params or {})
    session = _Session(default_domain_id() if domain_id is None else domain_id, params,
                       timeout_s)
    try:
        wall0 = time.perf_counter_ns()
        bag_s = 0.0
        bounds = [(0, 0)]
        for k, path in enumerate(paths):
            if k:   # a new recording: its time starts over, so the node's window does
                session.reset_window()
            bag_s += session.play(k, path, rate, len(paths), wall0, bag_s, progress)
            _drain(session.detector, session.listener, session.truth.gaze)
            bounds.append((len(session.listener.evals), len(session.listener.boxes)))
        wall_s = (time.perf_counter_ns() - wall0) / 1e9
        if progress:
            print('\r' + ' ' * 100 + '\r', end='', file=sys.stderr, flush=True)
        result = _result(paths, session.detector, session.listener, session.truth, bounds,
                         rate, eval_rate_hz, bag_s, wall_s)
        result.simulated = all(i and i.get('meta', {}).get('source') == 'simulated'
                               for i in infos)
        result.gt_protocol = in_protocol(result.gt_recording, result.gt_t, infos)
        return result
    finally:
        session.close()


class _Session:
    """The demo's DDS set-up on one domain id.

    The node has its own context and executor thread; the listener and the (unspun)
    replay node share a second context.
    """

    def __init__(self, domain: int, params: list[Parameter], timeout_s: float) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from gaze_object_detector.ros.detector_node import GazeObjectDetector, NODE_NAME

        self.timeout_s = timeout_s
        self.contexts = [Context(), Context()]
        for context in self.contexts:
            rclpy.init(context=context, domain_id=domain)
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)  # three threads share the GIL: keep hand-overs short
        self.executors: list[Executor] = []
        self.threads: list[threading.Thread] = []
        self.nodes: list[Node] = []
        self.replayer: Any = None
        self.truth = _Truth()
        try:
            self.detector = GazeObjectDetector(context=self.contexts[0],
                                               parameter_overrides=params)
            self.nodes.append(self.detector)
            side = rclpy.create_node('gaze_demo', context=self.contexts[1])
            self.nodes.append(side)
            self.listener = _Listener(side)
            from std_srvs.srv import Trigger
            self._reset = side.create_client(Trigger, f'/{NODE_NAME}/reset')
            self._trigger = Trigger.Request
            # The replay publishers live on a node that no executor spins: a player closing
            # its publishers must not race an executor thread waiting on them.
            self.replayer = rclpy.create_node('gaze_demo_replay', context=self.contexts[1])
            for node, context in zip(list(self.nodes), self.contexts):
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                self.executors.append(executor)
                self.threads.append(threading.Thread(target=executor.spin, daemon=True))
                self.threads[-1].start()
            wait_until(lambda: all(side.count_publishers(t) >= 1 for t in self.listener.topics),
                       timeout_s, 'demo: the listener did not discover the node (DDS '
                       'discovery on loopback failed)')
        except BaseException:
            self.close()
            raise

    def reset_window(self) -> None:
        """Call the node's ``~/reset`` (its window and last sample time start over)."""
        wait_until(self._reset.service_is_ready, self.timeout_s,
                   "demo: the node's ~/reset service was not discovered")
        future = self._reset.call_async(self._trigger())
        wait_until(future.done, self.timeout_s, 'demo: the node did not answer ~/reset')
        if not future.result().success:
            raise GazeDetectorError(f'demo: ~/reset failed: {future.result().message}')

    def play(self, k: int, path: Path, rate: float, n: int, wall0: int, bag_before: float,
             progress: bool) -> float:
        """Replay bag ``k``; return its span in seconds (KeyboardInterrupt if interrupted)."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEMO_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        truth, listener, detector = self.truth, self.listener, self.detector
        truth.k = k
        with bag_player.BagPlayer(path, self.replayer, rate=rate, qos=qos) as player:
            wait_until(lambda: player.wait_for_subscribers(1, 0.05, topics=[bag.GAZE_TOPIC])
                       and detector.count_publishers(bag.GAZE_TOPIC) >= 1, self.timeout_s,
                       f'demo: the node did not discover the replay of {path}')
            span = max((player.end_ns - player.start_ns) / 1e9, 1e-9)
            next_line = [0.0]

            def hook(topic: str, t: int, raw: bytes, wall: int) -> None:
                truth.on_publish(topic, t, raw, wall)
                if progress and time.monotonic() >= next_line[0]:
                    next_line[0] = time.monotonic() + 0.5
                    done = (t - player.start_ns) / 1e9
                    print(_progress_line(k, n, path.name, done / span, listener, truth,
                                         wall0, bag_before + done),
                          end='', file=sys.stderr, flush=True)
            stats = player.play(on_publish=hook)
            # Every sample in the node's reader before the publisher goes: a node behind
            # the replay must not lose the tail of the bag when the player closes.
            if not stats.interrupted:
                player.wait_for_acks(self.timeout_s)
        if stats.interrupted:
            raise KeyboardInterrupt
        return stats.bag_span_s

    def close(self) -> None:
        """Stop the executors, destroy the nodes, shut the contexts down."""
        import rclpy

        sys.setswitchinterval(self._switch)
        for executor in self.executors:
            executor.shutdown()
        for thread in self.threads:
            thread.join()
        for node in self.nodes:
            node.destroy_node()
        if self.replayer is not None:
            self.replayer.destroy_node()
        self.executors, self.threads, self.nodes, self.replayer = [], [], [], None
        for context in self.contexts:
            rclpy.try_shutdown(context=context)


def _result(paths: list[Path], detector: Any, listener: _Listener, truth: _Truth,
            bounds: list[tuple[int, int]], rate: float, eval_rate_hz: float, bag_s: float,
            wall_s: float) -> DemoResult:
    n = bounds[-1][0]
    recording = np.zeros(n, np.int64)
    boxes: dict[tuple[int, int], tuple[float, float, float, float]] = {}
    hypotheses: dict[tuple[int, int], float] = {}
    for k in range(len(paths)):
        recording[bounds[k][0]:bounds[k + 1][0]] = k
        for t, corners in listener.boxes[bounds[k][1]:bounds[k + 1][1]]:
            boxes[(k, t)] = corners
        for t, hyp in listener.hypotheses[bounds[k][1]:bounds[k + 1][1]]:
            hypotheses[(k, t)] = hyp  # appended with the boxes, so the same bounds
    stamps = np.asarray([t for _, t in listener.evals[:n]], np.int64)
    keys = list(zip(recording.tolist(), stamps.tolist()))
    # Paired by stamp: an evaluation detected an object iff a box with its stamp arrived.
    detected = np.array([key in boxes for key in keys], bool)
    box = np.array([boxes.get(key, (math.nan,) * 4) for key in keys],
                   np.float64).reshape(-1, 4)
    latency = np.array([(w - truth.gaze_wall[key]) / 1e9 if key in truth.gaze_wall
                        else math.nan for (w, _), key in zip(listener.evals[:n], keys)])
    gt_rec = np.array([k for k, _, _ in truth.frames], np.int64)
    gt_t = np.array([t for _, t, _ in truth.frames], np.int64)
    gt_box = np.array([truth.boxes.get((k, t), (math.nan,) * 4) for k, t, _ in truth.frames],
                      np.float64).reshape(-1, 4)
    score, pairing = pair_scores(listener.scores, keys, hypotheses)
    return DemoResult(
        bags=[str(p) for p in paths], model=detector.model_path, rate=rate,
        eval_rate_hz=eval_rate_hz, eval_recording=recording, eval_stamp=stamps,
        eval_detected=detected, eval_box=box, eval_latency_s=latency, gt_recording=gt_rec,
        gt_t=gt_t, gt_detected=np.array([d for _, _, d in truth.frames], bool), gt_box=gt_box,
        gaze_published=truth.gaze, gaze_received=detector.stats.received,
        evaluations_node=detector.online.counts.evaluations, bag_s=bag_s, wall_s=wall_s,
        eval_score=score, scores_received=len(listener.scores), score_pairing=pairing,
        operating=detector.online.operating_values(), fallback=detector.fallback_info())


def in_protocol(recording: np.ndarray, t: np.ndarray,
                infos: list[dict[str, Any] | None]) -> np.ndarray:
    """Per frame (bag index, time): inside a protocol phase its bag's recording stores."""
    out = np.zeros(len(t), bool)
    for k, info in enumerate(infos):
        phases = ((info or {}).get('meta') or {}).get('protocol') or {}
        sel = recording == k
        for span in phases.values() if isinstance(phases, dict) else ():
            if isinstance(span, (list, tuple)) and len(span) == 2:
                out[sel] |= (t[sel] >= int(span[0])) & (t[sel] <= int(span[1]))
    return out


def pair_scores(scores: list[float], keys: list[tuple[int, int]],
                hypotheses: dict[tuple[int, int], float]) -> tuple[np.ndarray, str]:
    """Pair ``object_score`` by order; check against each stamped Detection2D score.

    Args:
        scores: The ``object_score`` values in arrival order.
        keys: ``(bag, stamp)`` of each evaluation, in arrival order.
        hypotheses: ``(bag, stamp)`` -> score of each received Detection2D.

    Returns:
        The scores (all NaN when they cannot be paired) and ``'ok'`` or why not.
    """
    n = len(keys)
    if len(scores) != n:
        return np.full(n, math.nan), f'{len(scores)} object_score messages for {n} evaluations'
    score = np.asarray(scores, np.float64)
    where = {key: i for i, key in enumerate(keys)}
    bad = sum(key not in where or np.float32(hyp) != np.float32(score[where[key]])
              for key, hyp in hypotheses.items())
    if bad:
        return np.full(n, math.nan), f'{bad} Detection2D scores disagree (pairing lost)'
    return score, 'ok' if hypotheses or not n or conversions.VISION_MSGS else \
        'paired by order, unchecked without vision_msgs'
