"""``gaze-object-detector bench node``: the detector node against a bare rclpy echo node.

The driver (this process) publishes gaze at a fixed rate and receives the answers; the node
under test runs in a child process (its CPU share from ``/proc/<pid>/stat``). The nodes are
measured in the same run, one after the other, with the same topics, QoS and driver:

* the floor: a bare rclpy echo node that copies each PointStamped's header into the
  answer message (a prefilled one-detection Detection2DArray on ``detections``) and
  publishes it (what any Python ROS 2 node costs here);
* the detector node (``python -m gaze_object_detector.ros.detector_node``) with its default
  parameters (with vision_msgs: ``detections`` only), evaluating at every sample
  (``eval_rate_hz`` 0): one ``detections`` per sample;
* the detector evaluating at 30 Hz of message time (once per scene frame), which shows the
  input rate the node takes when the model is not run for every sample.

Without ``vision_msgs`` in this process (it is not a wheel; the test suite builds a
stand-in, scripts/build_test_interfaces.sh) the node runs with ``publish_legacy`` on (its
one output then: four messages per evaluation): the bench says so and times
``object_bbox_stamped``, which only detected windows get, against an echo that answers with
a PolygonStamped.

Latency is end to end: from just before the driver publishes a gaze sample to the receipt
of the answer that carries that sample's stamp. The gaze stream is a looped fixation the
bundle detects offline; the stamps advance 5 ms per sample (200 Hz of message time)
whatever the real rate. The input the detector took is its own ``samples received`` from
``/diagnostics``. A rate is sustained if at least 99% of the samples are taken and
answered and p99 stays under 20 ms. With ``rounds`` the targets are measured in turn that
many times (a change of load hits all alike); the summary takes medians.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any, TYPE_CHECKING

from gaze_object_detector.bags.format import header_stamp_ns
from gaze_object_detector.bench.node_summary import summary
from gaze_object_detector.bench.rates import RateResult, stop
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.ros.harness import BackgroundNode, localhost_by_default
import numpy as np

if TYPE_CHECKING:
    from gaze_object_detector.core.bundle import Bundle

DEFAULT_RATES = (200.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 4000.0, 6000.0,
                 8000.0)
SUSTAINED_SHARE = 0.99
SUSTAINED_P99_S = 0.020
_T0_NS = 1000 * 1_000_000_000
_STEP_NS = 5_000_000


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process (all threads), from /proc."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def fixation_stream(bundle: Bundle, n: int = 4096, seed: int = 0
                    ) -> tuple[np.ndarray, tuple[float, float, float], np.ndarray]:
    """Make a jittered fixation (n, 3) that ``bundle`` detects, looped every n samples.

    Candidates on a 5 x 5 grid of image points and three depths are screened in turn (every
    97th window detected); the first that passes is returned with its centre and, for every
    residue ``seq % n``, whether the bundle detects the window ending at that sample of the
    looped stream (offline, ``Bundle.predict``), which gives the expected answers.

    Raises:
        GazeDetectorError: No candidate passes the screening.
    """
    from gaze_object_detector.core.heatmap import featurize_arrays

    cfg = bundle.config
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, 1.0, (n, 3)) * np.array([6.0, 6.0, 0.03])
    t = np.arange(2 * n, dtype=np.int64) * _STEP_NS
    # Off the cell borders of common grids (0.5 is a border of every even grid).
    for z in (1.55, 3.05, 0.85):
        for fy in (0.47, 0.27, 0.67, 0.13, 0.83):
            for fx in (0.47, 0.27, 0.67, 0.13, 0.83):
                centre = (fx * cfg.width, fy * cfg.height, z)
                xyz = noise + np.array(centre)
                # Windows ending at samples n .. 2n-1 of the loop, i.e. residues 0 .. n-1
                # (the offline features, heatmap and events, equal the node's online ones).
                X = featurize_arrays(t, np.concatenate([xyz, xyz]), t[n:], cfg)[0]
                detected = np.asarray(bundle.predict(X)[1], bool)
                if detected[::97].all():
                    return xyz, centre, detected
    raise GazeDetectorError('bench node: the bundle detects no fixation on a 5x5 grid of '
                            'image points at 0.85/1.55/3.05 m; cannot measure detections')


def answer_kind() -> tuple[Any, str, bool]:
    """``(message class, topic, stamped_only)`` of the answers timed here (see the module)."""
    from gaze_object_detector.ros import conversions

    if conversions.VISION_MSGS:
        return conversions.Detection2DArray, 'detections', True
    from geometry_msgs.msg import PolygonStamped

    return PolygonStamped, 'object_bbox_stamped', False


class _Driver(BackgroundNode):
    """Publishes gaze and times the stamped answers (runs in the benchmark process)."""

    def __init__(self, domain_id: int, namespace: str, reliable: bool, depth: int,
                 capacity: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        super().__init__('bench_driver', namespace, domain_id)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        self.pub = self.node.create_publisher(PointStamped, 'gaze', qos)
        answer, topic, _ = answer_kind()
        # Raw: only the stamp is read (the driver must not be what limits the rate).
        self.sub = self.node.create_subscription(answer, topic, self._on_answer, qos,
                                                 raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      10)
        self._namespace = namespace
        self._diagnostics: tuple[float, dict[str, str]] | None = None
        self.msg = PointStamped()
        self.msg.header.frame_id = 'scene_camera'
        self.sent = np.full(capacity, np.nan)
        self.received = np.full(capacity, np.nan)
        self.seq = 0
        self.spin_in_background()

    def _on_answer(self, raw: bytes) -> None:
        seq = (header_stamp_ns(raw) - _T0_NS) // _STEP_NS
        if 0 <= seq < len(self.received):
            self.received[seq] = time.perf_counter()

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith(self._namespace + '/'):
                values = {kv.key: kv.value for kv in status.values}
                self._diagnostics = (time.monotonic(), values)

    def node_received(self, timeout: float = 5.0) -> int:
        """Return the node's 'samples received' from its next /diagnostics (1 Hz) message."""
        after = time.monotonic()
        end = after + timeout
        while time.monotonic() < end:
            diag = self._diagnostics
            if diag is not None and diag[0] > after:
                return int(diag[1]['samples received'])
            time.sleep(0.02)
        raise GazeDetectorError('bench node: no /diagnostics from the detector within '
                                f'{timeout:g} s')

    def wait_matched(self, child: subprocess.Popen, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if child.poll() is not None:
                raise GazeDetectorError(f'bench node: the node under test exited with '
                                        f'code {child.returncode} during start-up')
            if self.pub.get_subscription_count() and self.sub.get_publisher_count():
                return
            time.sleep(0.05)
        raise GazeDetectorError(f'bench node: the node under test did not connect within '
                                f'{timeout:g} s')

    def publish(self, xyz: np.ndarray, rate: float, seconds: float) -> tuple[int, int]:
        """Publish ``rate * seconds`` samples on schedule; return their seq range."""
        n = int(round(rate * seconds))
        first = self.seq
        period = 1.0 / rate
        msg, stamp, point = self.msg, self.msg.header.stamp, self.msg.point
        start = time.perf_counter()
        for i in range(n):
            due = start + i * period
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            seq = self.seq
            t = _T0_NS + seq * _STEP_NS
            stamp.sec, stamp.nanosec = divmod(t, 1_000_000_000)
            x, y, z = xyz[seq % len(xyz)]
            point.x, point.y, point.z = float(x), float(y), float(z)
            self.sent[seq] = time.perf_counter()
            self.pub.publish(msg)
            self.seq += 1
        return first, self.seq


def _start_child(eval_rate: float | None, model_path: str, reliable: bool, depth: int,
                 namespace: str, domain_id: int, log: Path) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    ros = ['--ros-args', '-r', f'__ns:={namespace}', '--log-level', 'warn']
    if eval_rate is None:
        cmd = [sys.executable, '-m', 'gaze_object_detector.bench.echo',
               '--depth', str(depth)] + (['--reliable'] if reliable else []) + ros
    else:
        qos = f'qos_overrides.{namespace}/gaze.subscription'
        answers = f'qos_overrides.{namespace}/{answer_kind()[1]}.publisher'
        cmd = [sys.executable, '-m', 'gaze_object_detector.ros.detector_node', *ros,
               '-p', f'model_path:={model_path}', '-p', f'eval_rate_hz:={float(eval_rate)!r}',
               '-p', 'min_fill:=1.0']
        if not answer_kind()[2]:   # no vision_msgs: the node needs the legacy topics
            cmd += ['-p', 'publish_legacy:=true']
        if reliable:
            cmd += ['-p', f'{qos}.reliability:=reliable']
        if depth != 10:
            cmd += ['-p', f'{qos}.depth:={depth}', '-p', f'{answers}.depth:={depth}']
    with open(log, 'ab') as out:
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)


def _samples_per_answer(eval_rate: float | None) -> int:
    """Gaze samples (5 ms of stamps apart) per evaluation at ``eval_rate`` Hz."""
    if not eval_rate:
        return 1
    return max(1, math.ceil(1e9 / eval_rate / _STEP_NS - 1e-9))


def _measure(driver: _Driver, child: subprocess.Popen, target: str,
             eval_rate: float | None, xyz: np.ndarray, detects: np.ndarray, rate: float,
             seconds: float) -> RateResult:
    cpu0, wall0 = _cpu_seconds(child.pid), time.perf_counter()
    first, last = driver.publish(xyz, rate, seconds)
    cpu1, wall1 = _cpu_seconds(child.pid), time.perf_counter()
    time.sleep(0.3)   # late answers
    sent = driver.sent[first:last]
    lat = driver.received[first:last] - sent
    lat = lat[np.isfinite(lat)]
    p50, p99 = (np.percentile(lat, [50, 99]) * 1e3) if len(lat) else (math.nan, math.nan)
    n = last - first
    if answer_kind()[2]:   # one stamped answer per evaluation, detected or not
        expected = float(n) if eval_rate is None else n / _samples_per_answer(eval_rate)
    elif eval_rate:
        expected = n * float(detects.mean()) / _samples_per_answer(eval_rate)
    else:   # exactly the windows of this phase that the bundle detects offline
        expected = float(detects[np.arange(first, last) % len(detects)].sum())
    return RateResult(target, rate, n, len(lat), float(p50), float(p99), expected=expected,
                      cpu_share=(cpu1 - cpu0) / max(wall1 - wall0, 1e-9),
                      min_share=SUSTAINED_SHARE, max_p99_ms=1e3 * SUSTAINED_P99_S)


def _rates(driver: _Driver, child: subprocess.Popen, target: str, eval_rate: float | None,
           xyz: np.ndarray, detects: np.ndarray, rates: Sequence[float],
           seconds: float) -> list[RateResult]:
    """Measure one node under test at each rate until one is not sustained (after 200)."""
    results = []
    before = driver.node_received() if eval_rate is not None else 0
    for rate in rates:
        result = _measure(driver, child, target, eval_rate, xyz, detects, rate, seconds)
        if eval_rate is not None:
            after = driver.node_received()
            result.received, before = after - before, after
        results.append(result)
        if rate > 200.0 and not result.sustained:
            break
    return results


def run_node_bench(model_path: str | os.PathLike | None = None,
                   rates: Sequence[float] | None = None, seconds: float = 3.0,
                   reliable: bool = False, domain_id: int | None = None,
                   depth: int = 10, eval_rate_hz: float = 30.0,
                   rounds: int = 1) -> str:
    """Measure the detector node against the echo floor; return the report as text.

    Args:
        model_path: Bundle for the detector (default: the shipped Pupil Invisible 3D bundle,
            with its 2D fallback in the node).
        rates: Gaze rates in Hz, tried in order until one is not sustained (after 200 Hz).
        seconds: Duration of each rate.
        reliable: Reliable QoS (default best effort, as the node's default).
        domain_id: ROS domain (default derived from the process id).
        depth: QoS history depth on both sides.
        eval_rate_hz: Also measure the detector evaluating at this rate of message time
            (30: once per scene frame); 0 to skip.
        rounds: Measure every target this many times, interleaved; the summary takes the
            median over the rounds.
    """
    from gaze_object_detector.core.bundle import load_bundle
    from gaze_object_detector.resources import default_bundle_path

    localhost_by_default()
    if domain_id is not None and not 0 <= domain_id <= 232:
        raise GazeDetectorError(f'bench node: domain id {domain_id} is out of range; use '
                                '0..232')
    path = str(model_path) if model_path else str(default_bundle_path(3))   # the 3D path
    bundle = load_bundle(path)
    xyz, centre, detects = fixation_stream(bundle)
    rates = sorted(float(r) for r in (rates or DEFAULT_RATES))
    if 200.0 not in rates:
        rates.insert(0, 200.0)
    targets: list[tuple[str, float | None]] = [('echo', None), ('detector', 0.0)]
    if eval_rate_hz > 0:
        targets.append((f'detector@{eval_rate_hz:g}Hz', float(eval_rate_hz)))
    domain = domain_id if domain_id is not None else 120 + os.getpid() % 100
    namespace = f'/bench_node_{os.getpid()}'
    warmup = 2.0
    capacity = int(rounds * len(targets) * (sum(r * seconds for r in rates) + 200 * warmup)
                   ) + 16
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)   # the answer thread must not wait 5 ms for the GIL
    driver = _Driver(domain, namespace, reliable, depth, capacity)
    log = Path(tempfile.mkstemp(prefix='bench_node_', suffix='.log')[1])
    try:
        results = _run_targets(driver, targets, rounds, path, reliable, depth, namespace,
                               domain, log, xyz, detects, rates, seconds, warmup)
    except GazeDetectorError as err:
        raise GazeDetectorError(f'{err}; its log: {log.read_text()[-2000:]}') from None
    finally:
        driver.close()
        sys.setswitchinterval(switch)
    log.unlink(missing_ok=True)
    return _report(results, bundle, path, centre, float(detects.mean()), reliable, depth,
                   seconds, domain)


def _run_targets(driver: _Driver, targets: list[tuple[str, float | None]], rounds: int,
                 path: str, reliable: bool, depth: int, namespace: str, domain: int,
                 log: Path, xyz: np.ndarray, detects: np.ndarray, rates: Sequence[float],
                 seconds: float, warmup: float) -> list[RateResult]:
    """Measure every target in turn, ``rounds`` times (a change of load hits all alike)."""
    results: list[RateResult] = []
    for k in range(rounds):
        for target, eval_rate in targets:
            child = _start_child(eval_rate, path, reliable, depth, namespace, domain, log)
            try:
                driver.wait_matched(child)
                driver.publish(xyz, 200.0, warmup)   # fills the window, warms caches
                time.sleep(0.3)
                for result in _rates(driver, child, target, eval_rate, xyz, detects, rates,
                                     seconds):
                    result.pass_ = k
                    results.append(result)
            finally:
                stop(child)
    return results


def _report(results: list[RateResult], bundle: Bundle, path: str,
            centre: tuple[float, float, float], detected: float, reliable: bool, depth: int,
            seconds: float, domain: int) -> str:
    _, topic, stamped = answer_kind()
    lines = ['bench node: the detector node vs a bare rclpy echo node (the floor)',
             ('  detector with its default parameters (vision_msgs installed: detections '
              'only); answers = detections (vision_msgs/Detection2DArray), one per '
              'evaluation') if stamped else
             ('  vision_msgs is not importable here: the defaults publish the legacy topics '
              '(4 messages per evaluation); answers = object_bbox_stamped of detected '
              'windows'),
             f'  model {path}:']
    lines += [f'    {line}' for line in bundle.describe().splitlines()[1:]]
    lines += [
        f'  QoS {"reliable" if reliable else "best effort"} depth {depth}, {seconds:g} s per '
        f'rate, domain {domain}, {os.cpu_count()} CPUs (load average '
        f'{os.getloadavg()[0]:.1f}); gaze: a fixation at ({centre[0]:.0f}, {centre[1]:.0f}) '
        f'px, {centre[2]:g} m ({100 * detected:.1f}% of its windows detected offline)',
        f'  input = samples the node took (its /diagnostics), answered = {topic} '
        'received / expected; latency = gaze publish -> answer receipt',
        '', f'  {"node":<16}{"rate Hz":>8}{"sent":>8}{"input":>8}{"answered":>10}'
            f'{"p50 ms":>9}{"p99 ms":>9}{"CPU %":>7}  sustained']
    for r in results:
        taken = '-' if r.received is None else f'{100 * r.input_share:.1f}%'
        lines.append(f'  {r.target:<16}{r.rate:>8.0f}{r.sent:>8}{taken:>8}'
                     f'{100 * r.share:>9.1f}%{r.p50_ms:>9.3f}{r.p99_ms:>9.3f}'
                     f'{100 * r.cpu_share:>7.1f}  {"yes" if r.sustained else "no"}')
    return '\n'.join(lines + summary(results))
