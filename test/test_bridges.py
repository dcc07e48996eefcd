"""The Pupil Core bridge end to end: a fake Pupil Remote on loopback -> the real node -> DDS.

The fake answers Pupil Remote's ``SUB_PORT`` and ``t`` (REQ/REP) and publishes
``[topic, msgpack payload]`` messages shaped as the Pupil Capture Network API documents
them, with a Pupil clock that runs at a known offset from the host (ROS) clock. The real
:class:`PupilCoreBridge` runs in a private ``rclpy.Context`` with its own domain id and a
subscriber checks what arrives on ``gaze``.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from gaze_object_detector.ros.bridges.base import BridgeError
from geometry_msgs.msg import PointStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

zmq = pytest.importorskip('zmq')
msgpack = pytest.importorskip('msgpack')
from gaze_object_detector.ros.bridges import pupil_core  # noqa: E402, I100, I202

W, H = 1280, 720
STEP_S = 0.005
TOPICS = ('gaze.3d.01.', 'gaze.3d.0.', 'gaze.3d.1.', 'gaze.2d.0.')
_counter = itertools.count()


class FakePupil:
    """Pupil Remote (REP) and the IPC backbone's PUB on 127.0.0.1, Pupil time = ROS - offset."""

    def __init__(self, offset_ns: int, port: int = 0) -> None:
        self.offset_ns = offset_ns
        self.ctx = zmq.Context()
        self.rep = self.ctx.socket(zmq.REP)
        self.pub = self.ctx.socket(zmq.PUB)
        for sock in (self.rep, self.pub):
            sock.setsockopt(zmq.LINGER, 0)
        if port:
            self.rep.bind(f'tcp://127.0.0.1:{port}')
            self.port = port
        else:
            self.port = self.rep.bind_to_random_port('tcp://127.0.0.1')
        self.pub_port = self.pub.bind_to_random_port('tcp://127.0.0.1')
        self.requests: list[str] = []
        self.notifications: list[dict] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def pupil_time(self) -> float:
        """Pupil time now, in seconds."""
        return (time.time_ns() - self.offset_ns) / 1e9

    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self.rep, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(20):
                continue
            parts = self.rep.recv_multipart()
            command = parts[0].decode()
            self.requests.append(command)
            if command.startswith('notify.') and len(parts) == 2:
                self.notifications.append(msgpack.unpackb(parts[1], raw=False))
                self.rep.send_string('Notification received.')
            elif command == 'SUB_PORT':
                self.rep.send_string(str(self.pub_port))
            elif command == 'PUB_PORT':
                self.rep.send_string('0')
            elif command == 't':
                self.rep.send_string(repr(self.pupil_time()))
            else:
                self.rep.send_string('Unknown command.')

    def send(self, topic: str, datum: dict) -> None:
        """Publish one message as Pupil Capture does (multipart topic, msgpack)."""
        self.pub.send_multipart([topic.encode(), msgpack.packb(datum, use_bin_type=True)])

    def send_frame(self, ts: float, data: bytes, width: int, height: int, fmt: str = 'jpeg',
                   index: int = 0) -> None:
        """Publish a scene frame as the Frame Publisher does: topic, msgpack header, bytes."""
        header = {'topic': 'frame.world', 'width': width, 'height': height, 'index': index,
                  'timestamp': ts, 'format': fmt}
        self.pub.send_multipart([b'frame.world', msgpack.packb(header, use_bin_type=True),
                                 data])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.rep.close(linger=0)
        self.pub.close(linger=0)
        self.ctx.term()


def gaze_datum(seq: int, ts: float, topic: str, confidence: float, depth_mm: float) -> dict:
    """Make a gaze datum shaped as the Network API documents it (seq coded in norm_pos x)."""
    datum = {'topic': topic, 'norm_pos': [seq / 1000.0, 0.25 + (seq % 7) / 10.0],
             'confidence': confidence, 'timestamp': ts, 'base_data': []}
    if '3d' in topic:
        datum['gaze_point_3d'] = [10.0, -20.0, depth_mm]
        datum['gaze_normal_3d'] = [0.0, 0.0, 1.0]
    return datum


class Harness:
    """The bridge and a collecting subscriber in a private context, spun in a thread."""

    def __init__(self, port: int, **params: object) -> None:
        k = next(_counter)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=(os.getpid() * 11 + k) % 80 + 101)
        self.ns = f'/test_bridge_{os.getpid()}_{k}'
        overrides = {'host': '127.0.0.1', 'port': port, 'image_width': W, 'image_height': H,
                     'request_timeout_s': 0.3, 'reconnect_max_s': 0.4, 'clock_period_s': 1.0,
                     'qos_depth': 1000, **params}
        self.bridge = pupil_core.PupilCoreBridge(
            context=self.context, namespace=self.ns,
            parameter_overrides=[Parameter(n, value=v) for n, v in overrides.items()])
        self.io = rclpy.create_node('collector', namespace=self.ns, context=self.context)
        self.got: list[PointStamped] = []
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.io.create_subscription(PointStamped, 'gaze', self.got.append, qos)
        self.diagnostics: list[dict[str, str]] = []
        self.io.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.bridge)
        self.executor.add_node(self.io)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(f'{self.ns}/pupil_core_bridge'):
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: B902 - shutdown ends the spin
            pass

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.bridge.destroy_node()
        self.io.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def wait_until(condition, timeout: float = 20.0, what: str = 'condition') -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f'timed out waiting for {what}'
        time.sleep(0.01)


def warm_up(fake: FakePupil, h: Harness) -> None:
    """Publish now-stamped samples until one arrives (the SUB socket has joined)."""
    n0 = len(h.got)
    end = time.monotonic() + 20.0
    while len(h.got) == n0:
        assert time.monotonic() < end, 'no gaze arrived from the bridge'
        fake.send('gaze.3d.01.', gaze_datum(999, fake.pupil_time(), 'gaze.3d.01.', 1.0, 900))
        time.sleep(0.02)
    time.sleep(0.05)   # late warm-up samples (they are told apart by their stamps)


def send_batch(fake: FakePupil, first: int, n: int) -> dict[int, dict]:
    """Publish n samples 5 ms apart in Pupil time, starting just after now; return them."""
    t0 = fake.pupil_time() + 0.01
    sent = {}
    for i in range(n):
        seq = first + i
        topic = TOPICS[seq % len(TOPICS)]
        confidence = 0.3 if seq % 5 == 0 else 0.95
        datum = gaze_datum(seq, t0 + i * STEP_S, topic, confidence, 500.0 + 10 * seq)
        fake.send(topic, datum)
        sent[seq] = {'datum': datum, 'stamp_ns': round(datum['timestamp'] * 1e9)
                     + fake.offset_ns}
    return sent


def match(got: list[PointStamped], sent: dict[int, dict]) -> dict[int, list[PointStamped]]:
    """Assign received messages to sent samples by stamp (5 ms apart)."""
    by_seq: dict[int, list[PointStamped]] = {}
    stamps = sorted((v['stamp_ns'], seq) for seq, v in sent.items())
    for msg in got:
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        stamp, seq = min(stamps, key=lambda s: abs(s[0] - t))
        if abs(stamp - t) < 2_000_000:
            by_seq.setdefault(seq, []).append(msg)
    return by_seq


def import_with_importer(sent: dict[int, dict], tmp_path: Path) -> dict[int, tuple]:
    """Run the same samples through ``import pupil-core`` (gaze_positions.csv)."""
    try:
        from gaze_object_detector.data.recording import import_pupil_core
    except ImportError:   # moved by the importer table
        from gaze_object_detector.data.importers.pupil_core import import_pupil_core
    path = tmp_path / 'gaze_positions.csv'
    order = sorted(sent, key=lambda s: sent[s]['datum']['timestamp'])
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['gaze_timestamp', 'norm_pos_x', 'norm_pos_y', 'confidence',
                         'gaze_point_3d_z'])
        for seq in order:
            d = sent[seq]['datum']
            z = d['gaze_point_3d'][2] if 'gaze_point_3d' in d else ''
            writer.writerow([repr(d['timestamp']), repr(d['norm_pos'][0]),
                             repr(d['norm_pos'][1]), d['confidence'], z])
    rec = import_pupil_core(path, (W, H), min_confidence=0.6)
    return {seq: tuple(rec.gaze_xyz[i]) for i, seq in enumerate(order)}


def check_batch(h: Harness, sent: dict[int, dict], tmp_path: Path) -> None:
    wait_until(lambda: len(match(h.got, sent)) == len(sent), what='the whole batch')
    by_seq = match(h.got, sent)
    imported = import_with_importer(sent, tmp_path)
    for seq, msgs in by_seq.items():
        assert len(msgs) == 1, f'sample {seq} published {len(msgs)} times'
        msg, d = msgs[0], sent[seq]['datum']
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert abs(t - sent[seq]['stamp_ns']) < 2_000_000
        assert msg.header.frame_id == 'scene_camera'
        ix, iy, iz = imported[seq]
        if d['confidence'] < 0.6:
            assert math.isnan(msg.point.x) and math.isnan(msg.point.y)
            assert math.isnan(msg.point.z)
            assert math.isnan(ix) and math.isnan(iy)
            continue
        nx, ny = d['norm_pos']
        assert msg.point.x == pytest.approx(nx * W) == pytest.approx(ix)
        assert msg.point.y == pytest.approx((1 - ny) * H) == pytest.approx(iy)
        if '3d' in d['topic']:
            assert msg.point.z == pytest.approx(d['gaze_point_3d'][2] / 1000) \
                == pytest.approx(iz)
        else:
            assert math.isnan(msg.point.z) and math.isnan(iz)


def test_pupil_core_end_to_end_with_restart(tmp_path: Path) -> None:
    """Pixels, depth, NaN, stamps on the ROS clock; the fake restarts: reconnect, no dups."""
    fake = FakePupil(offset_ns=time.time_ns() - 5_000 * 1_000_000_000)   # Pupil time 5000 s
    h = Harness(fake.port)
    try:
        warm_up(fake, h)
        first = send_batch(fake, 0, 60)
        check_batch(h, first, tmp_path)
        assert 'SUB_PORT' in fake.requests and 't' in fake.requests
        est = h.bridge.clock.estimate
        assert abs(est.offset_ns - fake.offset_ns) <= est.uncertainty_ns + 1000
        n_diag = len(h.diagnostics)
        wait_until(lambda: len(h.diagnostics) > n_diag, what='/diagnostics')
        diag = h.diagnostics[-1]
        assert diag['connection'] == 'streaming'
        assert abs(float(diag['clock offset (s)']) - fake.offset_ns / 1e9) < 1e-3
        assert float(diag['clock offset uncertainty (ms)']) >= 0
        assert int(diag['invalid samples published (NaN)']) >= 12   # 1 in 5 of 60
        # Pupil Capture restarts: new SUB port, and its clock starts again near 0.
        port = fake.port
        fake.close()
        wait_until(lambda: h.bridge.state != 'streaming', what='the bridge to notice')
        fake = FakePupil(offset_ns=time.time_ns() - 3 * 1_000_000_000, port=port)
        wait_until(lambda: h.bridge.state == 'streaming', what='the reconnect')
        warm_up(fake, h)
        second = send_batch(fake, 100, 60)
        check_batch(h, second, tmp_path)
        assert h.bridge.stats.connects == 2
        assert h.bridge.stats.failures >= 1
        stamps = [(m.header.stamp.sec, m.header.stamp.nanosec, m.point.x) for m in h.got]
        assert len(stamps) == len(set(stamps)), 'a sample was published twice'
    finally:
        h.close()
        fake.close()


def test_pupil_core_drops_malformed_messages(tmp_path: Path) -> None:
    """Bad payloads are counted and dropped; the stream goes on."""
    fake = FakePupil(offset_ns=time.time_ns() - 100 * 1_000_000_000)
    h = Harness(fake.port)
    try:
        warm_up(fake, h)
        fake.pub.send_multipart([b'gaze.3d.01.', b'\xc1 not msgpack'])
        fake.send('gaze.3d.01.', {'norm_pos': [0.5], 'confidence': 1.0, 'timestamp': 1.0})
        fake.send('gaze.2d.0.', {'confidence': 1.0, 'timestamp': fake.pupil_time()})
        wait_until(lambda: h.bridge.stats.malformed == 3, what='three malformed messages')
        sent = send_batch(fake, 0, 10)
        check_batch(h, sent, tmp_path)
    finally:
        h.close()
        fake.close()


def test_gaze_to_pixels() -> None:
    """The conversion: origin flip, mm -> m, NaN for low confidence and missing depth."""
    d = {'norm_pos': [0.25, 0.75], 'confidence': 0.9, 'gaze_point_3d': [1.0, 2.0, 1500.0]}
    assert pupil_core.gaze_to_pixels(d, 1280, 720, 0.6) == (320.0, 180.0, 1.5)
    d['gaze_point_3d'] = [1.0, 2.0, -5.0]
    assert math.isnan(pupil_core.gaze_to_pixels(d, 1280, 720, 0.6)[2])
    d['confidence'] = 0.5
    assert all(math.isnan(v) for v in pupil_core.gaze_to_pixels(d, 1280, 720, 0.6))


def test_bad_parameter_raises() -> None:
    """An out-of-range parameter is a BridgeError naming it."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=os.getpid() % 80 + 101)
    try:
        with pytest.raises(BridgeError, match='min_confidence'):
            pupil_core.PupilCoreBridge(context=context,
                                       parameter_overrides=[Parameter('min_confidence',
                                                                      value=1.5)])
        with pytest.raises(BridgeError, match='host'):
            pupil_core.PupilCoreBridge(context=context,
                                       parameter_overrides=[Parameter('host', value=' ')])
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('command', [
    ['-m', 'gaze_object_detector.ros.bridges.pupil_core'],
    ['-m', 'gaze_object_detector.ros.bridges.neon'],
    ['-m', 'gaze_object_detector.cli.main', 'bridge', 'pupil-core'],
    ['-m', 'gaze_object_detector.cli.main', 'bridge', 'neon']])
def test_bad_configuration_is_one_fatal_line(command: list[str]) -> None:
    """The executables print one [FATAL] line and exit 1 on a bad parameter."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(os.getpid() % 80 + 101))
    proc = subprocess.run([sys.executable, *command, '--ros-args', '-p', 'port:=70000'],
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    out = proc.stdout + proc.stderr
    assert out.count('[FATAL]') == 1 and 'port' in out and 'Traceback' not in out


def test_no_tracker_warns_with_a_count_and_ctrl_c_is_clean(tmp_path: Path) -> None:
    """Nothing at the port: throttled warnings with the failure count; SIGINT exits 0."""
    import signal
    import socket

    sock = socket.socket()
    sock.bind(('127.0.0.1', 0))     # bound, not listening: connections are refused
    log = tmp_path / 'bridge.log'
    env = dict(os.environ, ROS_DOMAIN_ID=str(os.getpid() % 80 + 101))
    try:
        with open(log, 'wb') as out:
            proc = subprocess.Popen(
                [sys.executable, '-m', 'gaze_object_detector.ros.bridges.pupil_core',
                 '--ros-args', '-p', f'port:={sock.getsockname()[1]}', '-p',
                 'request_timeout_s:=0.2', '-p', 'reconnect_max_s:=0.2'],
                env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            wait_until(lambda: 'failures so far' in log.read_text(), timeout=30.0,
                       what='the reconnect warning')
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=20) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        sock.close()
    text = log.read_text()
    assert 'Pupil Core unavailable' in text and '(1 failures so far)' in text
    assert 'Traceback' not in text


def test_bench_bridge_runs_both_targets() -> None:
    """``bench bridge`` measures the relay and the bridge in one run (figures not asserted)."""
    from gaze_object_detector.bench.bridge import run_bridge_bench

    text = run_bridge_bench(rates=[200.0], seconds=0.5,
                            domain_id=(os.getpid() * 19) % 80 + 101)
    rows = [line.split() for line in text.splitlines() if line.strip().startswith(
        ('relay ', 'bridge '))]
    expected = [('relay', '200', '100'), ('bridge', '200', '100')]
    assert [(r[0], r[1], r[2]) for r in rows] == expected
    assert 'at 200 Hz: bridge p50' in text
