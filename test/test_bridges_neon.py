"""The Neon bridge with pupil-labs-realtime-api's own decoding in the loop (loopback only).

* Gaze: RTP packets and an RTCP sender report are built byte for byte as the device's RTSP
  gaze stream carries them and handed to the library's ``RTSPGazeStreamer`` (its RTP/RTCP
  parsing, its RTCP-SR wallclock mapping and its payload decoding into ``GazeData`` /
  ``EyestateGazeData``); the real :class:`NeonBridge` consumes that iterator and publishes
  over real DDS, and a subscriber checks pixels, NaN for ``worn == False`` and stamps.
* Clock: the library's ``TimeOffsetEstimator`` against a time echo server on 127.0.0.1 whose
  clock runs at a known offset from the ROS clock.
* Status: the library's ``Status.from_dict`` on a status shaped as the HTTP API returns it.

The whole connection (HTTP, time echo, RTSP session, reconnect) against a loopback fake
device is in test_bridges_neon_device.py; mDNS discovery and the RTSP video session are not
tested (the scene frames are the library's ``VideoFrame`` around real PyAV frames).
"""

from __future__ import annotations

import asyncio
import itertools
import math
import os
import socket
import struct
import threading
import time

from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

pytest.importorskip('pupil_labs.realtime_api')
from aiortsp.rtcp.parser import RTCP  # noqa: E402, I100, I202
from dpkt.rtp import RTP  # noqa: E402, I100
from gaze_object_detector.ros.bridges import neon  # noqa: E402, I100, I202
from gaze_object_detector.ros.bridges.clock import (ClockEstimate,  # noqa: E402, I100
                                                    ClockOffsetEstimator)
from pupil_labs.realtime_api.models import Status  # noqa: E402, I100, I202
from pupil_labs.realtime_api.streaming.gaze import RTSPGazeStreamer  # noqa: E402

_counter = itertools.count()
NTP_1900 = 2208988800
RATE = 90000          # RTP clock of the stream (from the SDP's rtpmap)
PT = 99


class _Session:
    """What the library reads of an RTSP session: the SDP's media description."""

    sdp = {'medias': [{'type': 'application', 'attributes': {
        'rtpmap': {'pt': PT, 'encoding': 'com.pupillabs.gaze1', 'clockRate': RATE}}}]}


def rtcp_sender_report(unix_s: float, rtp_ts: int) -> bytes:
    """Build an RTCP SR (RFC 3550 6.4.1): NTP time of the RTP timestamp ``rtp_ts``."""
    ntp = unix_s + NTP_1900
    seconds = int(ntp)
    fraction = int((ntp - seconds) * 2 ** 32)
    return struct.pack('!BBHIIIIII', 0x80, 200, 6, 0x1234, seconds, fraction, rtp_ts, 0, 0)


def rtp_packet(seq: int, rtp_ts: int, payload: bytes) -> bytes:
    """Build an RTP packet (version 2, no CSRC) carrying one gaze payload."""
    return struct.pack('!BBHII', 0x80, PT, seq & 0xffff, rtp_ts & 0xffffffff, 0x1234) + payload


#: An eye state whose two axes are parallel (no depth): pupil, centre, axis per eye.
PARALLEL_EYES = tuple([3.5] + [1.0] * 6 + [3.4] + [1.0] * 6)


def payload(x: float, y: float, worn: bool, eyestate: bool | tuple[float, ...]) -> bytes:
    """Build a gaze payload as the device sends it: !ffB (9 bytes) or with eye state (65).

    ``eyestate`` True sends :data:`PARALLEL_EYES`; a tuple of 14 floats sends those.
    """
    raw = struct.pack('!ffB', x, y, 255 if worn else 0)
    if eyestate:
        raw += struct.pack('!14f', *(PARALLEL_EYES if eyestate is True else eyestate))
    return raw


def library_stream(samples: list[tuple[float, float, bool, bool | tuple[float, ...]]],
                   t0_s: float, step_s: float) -> RTSPGazeStreamer:
    """Feed the library's gaze streamer the bytes of an SR and one RTP packet per sample."""
    streamer = RTSPGazeStreamer('rtsp://127.0.0.1:9/?camera=gaze')   # never connected
    reader = streamer.reader
    reader.session = _Session()
    base = 1_000_000
    reader.handle_rtcp(RTCP.unpack(rtcp_sender_report(t0_s, base)))

    for i, (x, y, worn, eyestate) in enumerate(samples):
        ts = base + round(i * step_s * RATE)
        reader.handle_rtp(RTP(rtp_packet(i, ts, payload(x, y, worn, eyestate))))
    reader.queue.put_nowait(None)   # end of stream
    return streamer


@pytest.fixture
def refused_port():
    """Give a loopback port that refuses connections (the bridge's reader retries there)."""
    sock = socket.socket()
    sock.bind(('127.0.0.1', 0))
    yield sock.getsockname()[1]
    sock.close()


class Harness:
    """The Neon bridge and a collecting subscriber in a private context."""

    def __init__(self, port: int, **params: object) -> None:
        k = next(_counter)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=(os.getpid() * 13 + k) % 80 + 101)
        ns = f'/test_neon_{os.getpid()}_{k}'
        self.bridge = neon.NeonBridge(
            context=self.context, namespace=ns, parameter_overrides=[
                Parameter('address', value='127.0.0.1'), Parameter('port', value=port),
                Parameter('qos_depth', value=1000), Parameter('reconnect_max_s', value=1.0),
                *(Parameter(n, value=v) for n, v in params.items())])
        self.io = rclpy.create_node('collector', namespace=ns, context=self.context)
        self.got: list[PointStamped] = []
        self.io.create_subscription(PointStamped, 'gaze', self.got.append,
                                    QoSProfile(depth=1000,
                                               reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.bridge)
        self.executor.add_node(self.io)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        end = time.monotonic() + 20
        while not self.bridge.count_subscribers(f'{ns}/gaze'):
            assert time.monotonic() < end, 'the subscriber did not match'
            time.sleep(0.01)

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: B902
            pass

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.bridge.destroy_node()
        self.io.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def test_library_decoded_gaze_over_dds(refused_port: int) -> None:
    """Pixels as sent, NaN when not worn, stamps = device time + offset (within 2 ms)."""
    samples = [(100.0 + i, 200.0 + 2 * i, i % 4 != 3, i % 2 == 1) for i in range(40)]
    t0, step = 1_700_000_000.25, 0.005
    offset_ns = -123_456_789
    clock = ClockOffsetEstimator()
    clock.adopt(ClockEstimate(offset_ns=offset_ns, uncertainty_ns=500_000, rtt_ns=1_000_000,
                              round_trips=20, measured_at_ns=0))
    h = Harness(refused_port)
    try:
        asyncio.run(h.bridge.consume(library_stream(samples, t0, step).receive(), clock))
        end = time.monotonic() + 20
        while len(h.got) < len(samples):
            assert time.monotonic() < end, f'{len(h.got)} of {len(samples)} arrived'
            time.sleep(0.01)
        for i, (msg, (x, y, worn, _)) in enumerate(zip(h.got, samples)):
            t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert abs(t - (round((t0 + i * step) * 1e9) + offset_ns)) < 2_000_000
            assert math.isnan(msg.point.z)
            if worn:
                assert (msg.point.x, msg.point.y) == (x, y)
            else:
                assert math.isnan(msg.point.x) and math.isnan(msg.point.y)
        assert h.bridge.stats.invalid == sum(not s[2] for s in samples)
        # The same stream again: every sample is a repeat and is dropped.
        asyncio.run(h.bridge.consume(library_stream(samples, t0, step).receive(), clock))
        assert h.bridge.stats.duplicates == len(samples)
    finally:
        h.close()


def test_eye_state_depth_is_the_importers(refused_port: int) -> None:
    """The real Neon recording's eye state, streamed: z = import neon-recording's within 1 mm.

    The first 80 samples of test/data/neon_demo_recording (worn, before its first blink) go
    through the library's payload decoding (``EyestateGazeData``) and the bridge's per-sample
    path; the importer computes the same depth with the batch path. Without the eye state z
    is NaN, and ``/diagnostics`` names the depth source either way.
    """
    from pathlib import Path

    import pupil_labs.neon_recording as nr
    from gaze_object_detector.data.importers.neon_recording import read_neon_recording

    folder = Path(__file__).parent / 'data' / 'neon_demo_recording'
    imported = read_neon_recording(folder).recordings[0]
    eye = nr.open(folder).eyeball
    n = 80
    states = [tuple(float(v) for v in (3.0, *eye.center_left[i], *eye.optical_axis_left[i],
                                       3.0, *eye.center_right[i], *eye.optical_axis_right[i]))
              for i in range(n)]
    samples = [(*map(float, imported.gaze_xyz[i, :2]), True, states[i]) for i in range(n)]
    clock = ClockOffsetEstimator()
    clock.adopt(ClockEstimate(offset_ns=0, uncertainty_ns=1, rtt_ns=2, round_trips=1,
                              measured_at_ns=0))
    h = Harness(refused_port)
    try:
        assert h.bridge.diagnostic_values()['depth'] == 'none (no eye state streamed)'
        asyncio.run(h.bridge.consume(library_stream(samples, 1_700_000_000.0, 0.005).receive(),
                                     clock))
        end = time.monotonic() + 20
        while len(h.got) < n:
            assert time.monotonic() < end, f'{len(h.got)} of {n} arrived'
            time.sleep(0.01)
        z = np.array([m.point.z for m in h.got])
        want = imported.gaze_xyz[:n, 2]
        assert np.isfinite(want).all() and np.isfinite(z).all()
        assert np.abs(z - want).max() < 1e-3          # metres: within 1 mm
        assert 0.2 < np.median(z) < 2.0
        assert h.bridge.diagnostic_values()['depth'] == 'eye-state vergence'
        plain = [(100.0, 200.0, True, False)] * 3
        asyncio.run(h.bridge.consume(library_stream(plain, 1_700_000_001.0, 0.005).receive(),
                                     clock))
        while len(h.got) < n + 3:
            assert time.monotonic() < end, f'{len(h.got)} of {n + 3} arrived'
            time.sleep(0.01)
        assert all(math.isnan(m.point.z) for m in h.got[n:])
        assert h.bridge.diagnostic_values()['depth'] == 'none (no eye state streamed)'
    finally:
        h.close()


async def _time_echo_server(offset_ms: int) -> tuple[asyncio.AbstractServer, int]:
    """Serve the Time Echo protocol: echo the client's uint64 ms, add the device's ms."""
    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                data = await reader.readexactly(8)
                device_ms = time.time_ns() // 1_000_000 - offset_ms
                writer.write(data + struct.pack('!Q', device_ms))
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            writer.close()

    server = await asyncio.start_server(handle, '127.0.0.1', 0)
    return server, server.sockets[0].getsockname()[1]


def test_time_echo_offset(refused_port: int) -> None:
    """The library's time echo, shortest round trip kept: the known offset within +- 1 ms."""
    offset_ms = 7_654_321
    h = Harness(refused_port)

    async def run() -> ClockEstimate:
        server, port = await _time_echo_server(offset_ms)
        try:
            return await h.bridge.estimate_clock('127.0.0.1', port)
        finally:
            server.close()
            await server.wait_closed()
    try:
        est = asyncio.run(run())
        assert abs(est.offset_ns - offset_ms * 1_000_000) <= est.uncertainty_ns + 1_000_000
        assert est.uncertainty_ns >= 500_000     # the echo's 1 ms resolution
        assert est.round_trips == 20
    finally:
        h.close()


def _status(version: str, gaze_connected: bool = True) -> list[dict]:
    return [
        {'model': 'Phone', 'data': {'battery_level': 90, 'battery_state': 'OK',
                                    'device_id': 'abc', 'device_name': 'Neon Companion',
                                    'ip': '127.0.0.1', 'memory': 10 ** 9,
                                    'memory_state': 'OK', 'time_echo_port': 12321}},
        {'model': 'Hardware', 'data': {'version': version, 'module_serial': '123'}},
        {'model': 'Sensor', 'data': {'sensor': 'gaze', 'conn_type': 'DIRECT',
                                     'connected': gaze_connected, 'ip': '127.0.0.1',
                                     'port': 8086, 'protocol': 'rtsp',
                                     'params': 'camera=gaze'}},
        {'model': 'Sensor', 'data': {'sensor': 'world', 'conn_type': 'DIRECT',
                                     'connected': True, 'ip': '127.0.0.1', 'port': 8086,
                                     'protocol': 'rtsp', 'params': 'camera=world'}},
    ]


def test_device_info_from_status() -> None:
    """Scene size from the hardware (Neon 1600x1200, Invisible 1088x1080), URLs, echo port."""
    info = neon.device_info(Status.from_dict(_status('2')))
    assert (info.model, info.width, info.height) == ('Neon', 1600, 1200)
    assert info.gaze_url == 'rtsp://127.0.0.1:8086/?camera=gaze'
    assert info.time_echo_port == 12321
    info = neon.device_info(Status.from_dict(_status('1')))
    assert (info.width, info.height) == (1088, 1080)
    with pytest.raises(neon.TrackerUnavailable, match='gaze sensor'):
        neon.device_info(Status.from_dict(_status('2', gaze_connected=False)))
    with pytest.raises(neon.TrackerUnavailable, match='no glasses'):
        neon.device_info(Status.from_dict(_status('unknown')))


def test_missing_address_is_a_bridge_error() -> None:
    """Without address and discover the node refuses to start, naming the parameter."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=os.getpid() % 80 + 101)
    try:
        with pytest.raises(neon.BridgeError, match='address'):
            neon.NeonBridge(context=context)
    finally:
        rclpy.try_shutdown(context=context)


def test_scene_frames_become_jpeg_and_raw(refused_port: int) -> None:
    """Library VideoFrames -> scene_image/compressed (JPEG) and scene_image, frame-stamped."""
    import av
    from gaze_object_detector.render import codec
    from pupil_labs.realtime_api.streaming.video import VideoFrame
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage, Image

    bgr = np.zeros((120, 160, 3), np.uint8)
    bgr[:, :80] = (0, 0, 220)       # red on the left (BGR order)
    bgr[:, 80:] = (200, 100, 0)
    t0 = 1_700_000_000.5
    frames = [VideoFrame(av.VideoFrame.from_ndarray(bgr, format='bgr24'), t0 + k / 30)
              for k in range(3)]
    frames.append(frames[0])        # a repeat: dropped

    async def stream():
        for k, frame in enumerate(frames):
            yield frame
            end = time.monotonic() + 20
            while h.bridge.scene.published < min(k + 1, 3):   # the encoder thread is done
                assert time.monotonic() < end, 'the frame was not encoded'
                await asyncio.sleep(0.01)

    clock = ClockOffsetEstimator()
    clock.adopt(ClockEstimate(offset_ns=1_000, uncertainty_ns=1, rtt_ns=2, round_trips=1,
                              measured_at_ns=0))
    h = Harness(refused_port, publish_scene_video=True, scene_video_raw=True)
    jpeg: list[CompressedImage] = []
    raw: list[Image] = []
    h.io.create_subscription(CompressedImage, 'scene_image/compressed', jpeg.append,
                             qos_profile_sensor_data)
    h.io.create_subscription(Image, 'scene_image', raw.append, qos_profile_sensor_data)
    try:
        end = time.monotonic() + 20
        while h.bridge.count_subscribers(f'{h.bridge.get_namespace()}/scene_image') < 1:
            assert time.monotonic() < end, 'the scene subscriber did not match'
            time.sleep(0.01)
        asyncio.run(h.bridge.consume_scene(stream(), clock))
        while len(jpeg) < 3 or len(raw) < 3:
            assert time.monotonic() < end, f'{len(jpeg)} JPEG, {len(raw)} raw frames'
            time.sleep(0.01)
        assert h.bridge.stats.duplicates == 1 and h.bridge.stats.scene_skipped == 0
        for k, (c, r) in enumerate(zip(jpeg, raw)):
            stamp = c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec
            assert abs(stamp - (frames[k].timestamp_unix_ns + 1_000)) <= 1
            assert (r.header.stamp, r.encoding, r.width, r.height) == (c.header.stamp, 'bgr8',
                                                                       160, 120)
            assert bytes(r.data) == bgr.tobytes()
            rgb = codec.decode_jpeg(c.data).astype(int)
            assert c.format == 'jpeg' and rgb.shape == (120, 160, 3)
            assert abs(rgb[:, :70] - (220, 0, 0)).max() <= 12
            assert abs(rgb[:, 90:] - (0, 100, 200)).max() <= 12
    finally:
        h.close()
