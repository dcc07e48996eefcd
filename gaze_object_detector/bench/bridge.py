"""``gaze-object-detector bench bridge``: the Pupil Core bridge against a bare ZMQ -> rclpy relay.

This process plays Pupil Capture on 127.0.0.1 (Pupil Remote answering ``SUB_PORT`` and
``t``, and the IPC backbone's PUB sending ``gaze.3d.01.`` msgpack messages at a fixed rate)
and receives the PointStamped messages on ``gaze``. The node under test runs in a child
process; both are measured in the same run, one after the other, against the same fake:

* the floor: a bare relay (ZMQ SUB -> msgpack -> PointStamped, no clock mapping, no checks,
  no diagnostics), what any Python bridge costs here;
* the bridge (``python -m gaze_object_detector.ros.bridges.pupil_core``).

Latency is from just before the fake sends a sample to its receipt here (the sample is
identified by its x pixel). A rate is sustained when every sample arrives (no loss); p99
is reported beside it (on a loaded machine it shows scheduling stalls, not loss).
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import closing
import os
from pathlib import Path
import subprocess
import sys
import threading
import time
from typing import Any

from gaze_object_detector.bench.rates import (at, child_log, percentiles_ms, RateResult, stop,
                                              sustained_lines, until_not_sustained)
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.ros.harness import BackgroundNode
import numpy as np

DEFAULT_RATES = (200.0, 500.0, 1000.0, 2000.0, 4000.0)
WIDTH, HEIGHT = 1280, 720
_SEQ_SCALE = 2 ** 20            # nx = seq / 2**20: x = nx * 1280 is exact, seq = x * 2**20 / W


class _FakeCapture:
    """Pupil Remote (REP) and the IPC backbone (PUB) on 127.0.0.1."""

    def __init__(self) -> None:
        import msgpack
        import zmq

        self._zmq, self._pack = zmq, msgpack.packb
        self.ctx = zmq.Context()
        self.rep = self.ctx.socket(zmq.REP)
        self.pub = self.ctx.socket(zmq.PUB)
        self.pub.setsockopt(zmq.SNDHWM, 100000)
        self.port = self.rep.bind_to_random_port('tcp://127.0.0.1')
        self.pub_port = self.pub.bind_to_random_port('tcp://127.0.0.1')
        self._t0 = time.monotonic() - 1000.0     # Pupil time: 1000 s at start
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def pupil_time(self) -> float:
        return time.monotonic() - self._t0

    def _serve(self) -> None:
        poller = self._zmq.Poller()
        poller.register(self.rep, self._zmq.POLLIN)
        while not self._stop.is_set():
            if poller.poll(50):
                command = self.rep.recv_string()
                self.rep.send_string(str(self.pub_port) if command == 'SUB_PORT' else
                                     repr(self.pupil_time()) if command == 't' else '0')

    def send(self, seq: int) -> None:
        datum = {'topic': 'gaze.3d.01.', 'norm_pos': [seq / _SEQ_SCALE, 0.5],
                 'confidence': 0.95, 'timestamp': self.pupil_time(),
                 'gaze_point_3d': [0.0, 0.0, 800.0], 'base_data': []}
        self.pub.send_multipart([b'gaze.3d.01.', self._pack(datum, use_bin_type=True)])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.rep.close(linger=0)
        self.pub.close(linger=0)
        self.ctx.term()


class _Receiver(BackgroundNode):
    """Subscribes ``gaze`` and records the receipt time of each sample (by seq)."""

    def __init__(self, domain_id: int, namespace: str, capacity: int) -> None:
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        super().__init__('bench_bridge_receiver', namespace, domain_id)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(PointStamped, 'gaze', self._on_gaze, qos)
        self.received = np.full(capacity, np.nan)
        self.count = 0
        self.spin_in_background()

    def _on_gaze(self, msg: Any) -> None:
        now = time.perf_counter()
        seq = int(round(msg.point.x / WIDTH * _SEQ_SCALE))
        if 0 <= seq < len(self.received):
            self.received[seq] = now
        self.count += 1


def _start_child(target: str, port: int, namespace: str, domain_id: int,
                 log: Path) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ros = ['--ros-args', '-r', f'__ns:={namespace}', '--log-level', 'warn']
    if target == 'relay':
        cmd = [sys.executable, '-m', 'gaze_object_detector.bench.bridge', '--relay',
               str(port), *ros]
    else:
        cmd = [sys.executable, '-m', 'gaze_object_detector.ros.bridges.pupil_core', *ros,
               '-p', f'port:={port}', '-p', 'qos_depth:=1000', '-p', f'image_width:={WIDTH}',
               '-p', f'image_height:={HEIGHT}']
    with open(log, 'ab') as out:
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)


def _publish(fake: _FakeCapture, sent: np.ndarray, first: int, rate: float,
             seconds: float) -> int:
    n = int(round(rate * seconds))
    period = 1.0 / rate
    start = time.perf_counter()
    for i in range(n):
        wait = start + i * period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        sent[first + i] = time.perf_counter()
        fake.send(first + i)
    return first + n


def _wait_connected(fake: _FakeCapture, receiver: _Receiver, child: subprocess.Popen,
                    sent: np.ndarray, seq: int, timeout: float = 30.0) -> int:
    end = time.monotonic() + timeout
    n0 = receiver.count
    while receiver.count == n0:
        if child.poll() is not None:
            raise GazeDetectorError(f'bench bridge: the node under test exited with code '
                                    f'{child.returncode} during start-up')
        if time.monotonic() > end:
            raise GazeDetectorError(f'bench bridge: no gaze from the node under test within '
                                    f'{timeout:g} s')
        sent[seq] = time.perf_counter()
        fake.send(seq)
        seq += 1
        time.sleep(0.02)
    return _publish(fake, sent, seq, 200.0, 1.0)      # warm-up


def run_bridge_bench(rates: Sequence[float] | None = None, seconds: float = 3.0,
                     domain_id: int | None = None) -> str:
    """Measure the bridge against the bare relay; return the report as text."""
    if domain_id is not None and not 0 <= domain_id <= 232:
        raise GazeDetectorError(f'bench bridge: domain id {domain_id} is out of range; use '
                                '0..232')
    rates = sorted(float(r) for r in (rates or DEFAULT_RATES))
    if 200.0 not in rates:
        rates.insert(0, 200.0)
    domain = domain_id if domain_id is not None else 120 + (os.getpid() + 37) % 100
    namespace = f'/bench_bridge_{os.getpid()}'
    capacity = int(2 * (sum(rates) * seconds + 2000)) + 16
    sent = np.full(capacity, np.nan)
    results: list[RateResult] = []
    seq = 0
    with child_log('bench_bridge_') as log, closing(_FakeCapture()) as fake, \
            closing(_Receiver(domain, namespace, capacity)) as receiver:
        for target in ('relay', 'bridge'):
            child = _start_child(target, fake.port, namespace, domain, log)
            try:
                seq = _wait_connected(fake, receiver, child, sent, seq)
                time.sleep(0.3)

                def measure(rate: float, target: str = target) -> RateResult:
                    nonlocal seq
                    first = seq
                    seq = _publish(fake, sent, first, rate, seconds)
                    time.sleep(0.3)     # late samples
                    lat = receiver.received[first:seq] - sent[first:seq]
                    return RateResult(target, rate, seq - first,
                                      int(np.isfinite(lat).sum()), *percentiles_ms(lat))

                results += until_not_sustained(rates, measure)
            finally:
                stop(child)
    return _report(results, seconds, domain)


def _report(results: list[RateResult], seconds: float, domain: int) -> str:
    lines = ['bench bridge: fake Pupil Capture (loopback ZMQ, msgpack gaze.3d.01.) -> '
             'PointStamped on gaze',
             f'  {seconds:g} s per rate, domain {domain}, {os.cpu_count()} CPUs (load '
             f'average {os.getloadavg()[0]:.1f}); latency = ZMQ send -> PointStamped receipt',
             '', f'  {"target":<8}{"rate Hz":>9}{"sent":>8}{"received":>10}{"p50 ms":>9}'
                 f'{"p99 ms":>9}  no loss']
    for r in results:
        lines.append(f'  {r.target:<8}{r.rate:>9.0f}{r.sent:>8}{r.answered:>10}'
                     f'{r.p50_ms:>9.3f}{r.p99_ms:>9.3f}  {"yes" if r.sustained else "no"}')
    relay, bridge = at(results, 'relay', 200.0), at(results, 'bridge', 200.0)
    if relay and bridge:
        lines += ['', f'  at 200 Hz: bridge p50 {bridge.p50_ms:.3f} ms = relay '
                      f'{relay.p50_ms:.3f} ms {bridge.p50_ms - relay.p50_ms:+.3f} ms (goal '
                      f'< +0.3); p99 {bridge.p99_ms:.3f} vs {relay.p99_ms:.3f} ms']
    return '\n'.join(lines + sustained_lines(results, lambda r: 'no loss',
                                             {'bridge': ' (goal 1000)'}))


def _relay_main(argv: list[str]) -> int:
    """Child process: the bare relay (ZMQ SUB -> msgpack -> PointStamped)."""
    import msgpack
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    import zmq

    port = int(argv[argv.index('--relay') + 1])
    rclpy.init(args=argv)
    node = rclpy.create_node('bench_relay')
    pub = node.create_publisher(PointStamped, 'gaze', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    ctx = zmq.Context()
    req = ctx.socket(zmq.REQ)
    req.connect(f'tcp://127.0.0.1:{port}')
    req.send_string('SUB_PORT')
    sub = ctx.socket(zmq.SUB)
    sub.connect(f'tcp://127.0.0.1:{req.recv_string()}')
    sub.setsockopt_string(zmq.SUBSCRIBE, 'gaze.')
    stop = threading.Event()

    def relay() -> None:
        msg = PointStamped()
        while not stop.is_set():
            if not sub.poll(100):
                continue
            datum = msgpack.unpackb(sub.recv_multipart()[1], raw=False)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                int(datum['timestamp'] * 1e9), 1_000_000_000)
            nx, ny = datum['norm_pos']
            msg.point.x, msg.point.y = nx * WIDTH, (1.0 - ny) * HEIGHT
            msg.point.z = datum['gaze_point_3d'][2] / 1000.0
            pub.publish(msg)

    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stop.set()
        thread.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
        sub.close(linger=0)
        req.close(linger=0)
        ctx.term()
    return 0


if __name__ == '__main__':
    if '--relay' in sys.argv:
        sys.exit(_relay_main(sys.argv))
    sys.exit('usage: python -m gaze_object_detector.bench.bridge --relay PORT [--ros-args ...]')
