"""Scene video end to end: a fake Pupil Capture's ``frame.world`` -> bridge -> overlay -> pixels.

The fake (test_bridges.FakePupil) answers Pupil Remote on loopback and publishes gaze and
Frame Publisher messages (``[b'frame.world', msgpack header, JPEG bytes]``, real JPEG made
with Pillow). The real :class:`PupilCoreBridge` publishes ``scene_image/compressed`` and
``scene_image``; the real :class:`SceneOverlay` draws on them; the test reads the pixels of
``scene_overlay`` back: red at the gaze point, green on the box outline, yellow on the trail.
"""

from __future__ import annotations

import io
import os
import time

from geometry_msgs.msg import Point32, PolygonStamped
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float32

PIL = pytest.importorskip('PIL.Image')
from gaze_object_detector.render import codec  # noqa: E402, I100, I202
from gaze_object_detector.render.overlay import BOX, GAZE, TRAIL  # noqa: E402
from gaze_object_detector.ros import conversions  # noqa: E402
from gaze_object_detector.ros.overlay_node import SceneOverlay  # noqa: E402
from test_bridges import FakePupil, Harness, wait_until, warm_up  # noqa: E402, I100

W, H = 320, 240
GREY = 128
MS = 1_000_000


def _grey_jpeg() -> bytes:
    out = io.BytesIO()
    PIL.new('RGB', (W, H), (GREY, GREY, GREY)).save(out, format='JPEG', quality=90)
    return out.getvalue()


def _stamp(msg: object) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _gaze(fake: FakePupil, ts: float, x: float, y: float) -> None:
    datum = {'topic': 'gaze.3d.01.', 'norm_pos': [x / W, 1.0 - y / H], 'confidence': 1.0,
             'timestamp': ts, 'base_data': []}
    fake.send('gaze.3d.01.', datum)


def _publish_detection(h: Harness, pubs: dict, kind: str, t_ns: int,
                       box: tuple[float, float, float, float], score: float) -> None:
    x1, y1, x2, y2 = box
    if kind == 'detections':
        msg = conversions.Detection2DArray()
        det = conversions.Detection2D()
        conversions.ns_to_stamp(t_ns, msg.header.stamp)
        det.bbox.center.position.x, det.bbox.center.position.y = (x1 + x2) / 2, (y1 + y2) / 2
        det.bbox.size_x, det.bbox.size_y = x2 - x1, y2 - y1
        hyp = conversions.ObjectHypothesisWithPose()
        hyp.hypothesis.class_id, hyp.hypothesis.score = 'object', score
        det.results = [hyp]
        msg.detections = [det]
        pubs['detections'].publish(msg)
        return
    pubs['score'].publish(Float32(data=score))
    poly = PolygonStamped()
    conversions.ns_to_stamp(t_ns, poly.header.stamp)
    poly.polygon.points = [Point32(x=x1, y=y1), Point32(x=x2, y=y1), Point32(x=x2, y=y2),
                           Point32(x=x1, y=y2)]
    pubs['box'].publish(poly)


def _setup(h: Harness, kind: str) -> tuple[SceneOverlay, dict, dict]:
    overlay = SceneOverlay(context=h.context, namespace=h.ns)
    h.executor.add_node(overlay)
    got: dict[str, list] = {'overlay': [], 'compressed': [], 'raw': [], 'overlay_jpeg': []}
    sensor = qos_profile_sensor_data
    h.io.create_subscription(Image, 'scene_overlay', got['overlay'].append, 10)
    h.io.create_subscription(CompressedImage, 'scene_overlay/compressed',
                             got['overlay_jpeg'].append, 10)
    h.io.create_subscription(CompressedImage, 'scene_image/compressed', got['compressed'].append,
                             sensor)
    h.io.create_subscription(Image, 'scene_image', got['raw'].append, sensor)
    if kind == 'detections':
        pubs = {'detections': h.io.create_publisher(conversions.Detection2DArray,
                                                    'detections', 10)}
    else:
        pubs = {'box': h.io.create_publisher(PolygonStamped, 'object_bbox_stamped', 10),
                'score': h.io.create_publisher(Float32, 'object_score', 10)}
    wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()),
               what='the overlay to subscribe to the detections')
    return overlay, got, pubs


@pytest.mark.parametrize('kind', ['detections', 'legacy'])
def test_overlay_draws_gaze_and_box_on_bridged_frames(kind: str) -> None:
    """Frames through the bridge; detections paired by stamp, in reversed arrival order."""
    if kind == 'detections' and not conversions.VISION_MSGS:
        if os.environ.get('GAZE_TEST_REQUIRE_VISION_MSGS'):
            pytest.fail('vision_msgs does not import: run scripts/test.sh')
        pytest.skip('vision_msgs is not importable (scripts/test.sh builds a stand-in)')
    fake = FakePupil(offset_ns=time.time_ns() - 2_000 * 1_000_000_000)
    h = Harness(fake.port, image_width=W, image_height=H, publish_scene_video=True,
                scene_video_raw=True)
    try:
        overlay, got, pubs = _setup(h, kind)
        warm_up(fake, h)
        assert {'subject': 'start_plugin', 'name': 'Frame_Publisher',
                'args': {'format': 'jpeg'}} in fake.notifications
        ts = fake.pupil_time() + 1.0          # the frame's Pupil time, 1 s ahead
        t_ros = round(ts * 1e9) + fake.offset_ns
        good, late = (150.0, 100.0, 250.0, 180.0), (260.0, 195.0, 310.0, 230.0)
        # The later-stamped detection arrives first; the frame must show the earlier one.
        _publish_detection(h, pubs, kind, t_ros + 30 * MS, late, 0.3)
        _publish_detection(h, pubs, kind, t_ros - 20 * MS, good, 0.9)
        wait_until(lambda: len(overlay.pairing.detections.t) == 2, what='both detections')
        for k in range(20):        # 0.7..0.6 s before: older than the 0.5 s trail
            _gaze(fake, ts - 0.7 + k * 0.005, 300.0, 20.0)
        for k in range(20):        # a horizontal run 0.4..0.3 s before the frame
            _gaze(fake, ts - 0.4 + k * 0.005, 40.0 + 4.0 * k, 200.0)
        for k in range(40):        # then a fixation up to and past the frame
            _gaze(fake, ts - 0.15 + k * 0.005, 80.0, 60.0)
        fake.send_frame(ts, _grey_jpeg(), W, H)
        wait_until(lambda: got['overlay'] and got['compressed'] and got['raw']
                   and got['overlay_jpeg'], what='the overlay image, raw and compressed')
        frame = got['compressed'][-1]
        assert frame.format == 'jpeg' and abs(_stamp(frame) - t_ros) < 2 * MS
        raw = got['raw'][-1]
        assert (raw.width, raw.height, raw.encoding) == (W, H, 'bgr8')
        assert _stamp(raw) == _stamp(frame)
        scene = codec.to_rgb(raw.data, raw.width, raw.height, raw.step, raw.encoding)
        assert abs(scene.astype(int) - GREY).max() <= 3      # the JPEG, decoded
        out = got['overlay'][-1]
        assert (out.width, out.height, out.encoding) == (W, H, 'bgr8')
        assert _stamp(out) == _stamp(frame) and out.header.frame_id == 'scene_camera'
        rgb = codec.to_rgb(out.data, out.width, out.height, out.step, out.encoding)
        assert tuple(rgb[60, 80]) == GAZE                         # the gaze point
        assert tuple(rgb[200, 60]) == TRAIL                       # the trail
        assert tuple(rgb[20, 300]) != TRAIL                       # too old for the trail
        assert tuple(rgb[140, 150]) == BOX and tuple(rgb[100, 200]) == BOX   # the box
        assert tuple(rgb[210, 260]) != BOX                        # not the later box
        assert abs(rgb[140, 200].astype(int) - GREY).max() <= 3   # inside: the scene
        jpeg = codec.decode_jpeg(got['overlay_jpeg'][-1].data)
        assert jpeg.shape == (H, W, 3)
        red = jpeg[59:62, 79:82].reshape(-1, 3).mean(axis=0)   # lossy: red, not exact
        assert red[0] > red[1] + 80 and red[0] > red[2] + 80
    finally:
        h.close()
        fake.close()


def test_bgr_and_gray_frames_are_encoded_and_yuv_dropped() -> None:
    """The Frame Publisher's raw formats: BGR and gray become JPEG; YUV is counted, dropped."""
    fake = FakePupil(offset_ns=time.time_ns() - 50 * 1_000_000_000)
    h = Harness(fake.port, image_width=W, image_height=H, publish_scene_video=True,
                frame_format='bgr')
    try:
        got: list[CompressedImage] = []
        h.io.create_subscription(CompressedImage, 'scene_image/compressed', got.append,
                                 qos_profile_sensor_data)
        warm_up(fake, h)
        assert fake.notifications[-1]['args'] == {'format': 'bgr'}
        bgr = np.zeros((H, W, 3), np.uint8)
        bgr[:, :, 0] = 200           # blue in BGR order
        ts = fake.pupil_time()
        fake.send_frame(ts, bgr.tobytes(), W, H, 'bgr', 1)
        fake.send_frame(ts + 0.033, np.full((H, W), 60, np.uint8).tobytes(), W, H, 'gray', 2)
        fake.send_frame(ts + 0.066, b'\0' * (W * H * 2), W, H, 'yuv', 3)
        fake.send_frame(ts + 0.010, bgr.tobytes(), W, H, 'bgr', 4)   # older: a duplicate
        wait_until(lambda: len(got) == 2 and h.bridge.stats.malformed == 1
                   and h.bridge.stats.duplicates >= 1, what='two frames and one dropped')
        blue, grey = (codec.decode_jpeg(m.data).astype(int) for m in got)
        assert abs(blue - (0, 0, 200)).max() <= 12
        assert abs(grey - 60).max() <= 3
    finally:
        h.close()
        fake.close()
