"""The overlay's pieces: image codec, drawing (pixels read back), pairing by stamp, the scene.

The node itself, fed through the Pupil Core bridge from a fake Pupil Capture, is tested in
test_bridges.py; here it also runs on the legacy topics and on ``replay --scene-video``.
"""

from __future__ import annotations

import math
import os
import threading
import time

from gaze_object_detector.data.simulate.scene import (BACKGROUND, OBJECT_EDGE, OBJECT_FILL,
                                                      render_scene)
from gaze_object_detector.render import codec
from gaze_object_detector.render.overlay import (BOX, draw_overlay, GAZE, OverlayContent,
                                                 TEXT, TEXT_BACK, TRAIL)
from gaze_object_detector.render.pairing import OverlayPairing
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

PIL = pytest.importorskip('PIL.Image')
MS = 1_000_000


def _noise(h: int, w: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize('encoding', ['bgr8', 'rgb8', 'mono8'])
def test_to_rgb_reads_each_encoding_with_row_padding(encoding: str) -> None:
    rgb = _noise(5, 7)
    if encoding == 'mono8':
        rgb[:] = rgb[:, :, :1]
    channels = codec.ENCODINGS[encoding]
    pixels = {'bgr8': rgb[:, :, ::-1], 'rgb8': rgb, 'mono8': rgb[:, :, :1]}[encoding]
    step = 7 * channels + 3   # padded rows
    data = bytearray(5 * step)
    for r in range(5):
        data[r * step:r * step + 7 * channels] = np.ascontiguousarray(pixels[r]).tobytes()
    np.testing.assert_array_equal(codec.to_rgb(bytes(data), 7, 5, step, encoding), rgb)


def test_codec_errors_name_what_is_wrong() -> None:
    with pytest.raises(codec.ImageError, match="'yuv422'"):
        codec.to_rgb(b'\0' * 100, 5, 5, 10, 'yuv422')
    with pytest.raises(codec.ImageError, match='99 bytes of data, 150 expected'):
        codec.to_rgb(b'\0' * 99, 10, 5, 30, 'bgr8')
    with pytest.raises(codec.ImageError, match='cannot be decoded'):
        codec.decode_jpeg(b'\xff\xd8 not a jpeg')


def test_jpeg_round_trip_is_close() -> None:
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :32] = (200, 40, 40)
    rgb[:, 32:] = (30, 160, 220)
    back = codec.decode_jpeg(codec.encode_jpeg(rgb, 95))
    assert back.shape == rgb.shape
    # JPEG is lossy: within 12 levels away from the colour edge.
    assert np.abs(back[:, :28].astype(int) - rgb[:, :28]).max() <= 12
    assert np.abs(back[:, 36:].astype(int) - rgb[:, 36:]).max() <= 12


def test_draw_overlay_pixels() -> None:
    scene = np.full((240, 320, 3), 90, np.uint8)
    trail = np.array([[40.0, 200.0], [120.0, 200.0], [math.nan, math.nan], [300.0, 20.0],
                      [80.0, 60.0]])
    content = OverlayContent(trail, (80.0, 60.0), (150.0, 100.0, 250.0, 180.0), True, 0.9)
    out = draw_overlay(scene, content)
    assert out.shape == scene.shape and out.dtype == np.uint8
    assert scene.max() == 90   # the input is not changed
    assert tuple(out[60, 80]) == GAZE                        # the gaze point
    assert tuple(out[200, 80]) == TRAIL                      # on the trail's first run
    assert tuple(out[140, 150]) == BOX and tuple(out[180, 200]) == BOX   # box outline
    assert tuple(out[140, 200]) == (90, 90, 90)              # inside the box: untouched
    # The NaN breaks the trail: nothing between (120, 200) and (300, 20).
    assert tuple(out[110, 210]) == (90, 90, 90)
    corner = out[:40, :200].reshape(-1, 3)
    assert (corner == TEXT).all(axis=1).any() and (corner == TEXT_BACK).all(axis=1).any()
    assert content.label() == 'object  score 0.90'
    # Not detected: no box, whatever box is given.
    out = draw_overlay(scene, OverlayContent(trail, None, (150.0, 100.0, 250.0, 180.0), False))
    assert tuple(out[140, 150]) == (90, 90, 90) and tuple(out[60, 80]) != GAZE
    assert OverlayContent(trail, None, None, None).label() == 'no detection yet'


def test_pairing_is_by_stamp_not_by_arrival() -> None:
    p = OverlayPairing(trail_s=0.5, max_wait_s=0.3, detection_max_age_s=0.5)
    p.add_frame(1000 * MS, 'frame', wall_s=0.0)
    # Later-stamped output arrives first; the frame must take the one stamped before it.
    p.add_detection(1030 * MS, True, 0.2, (0.0, 0.0, 1.0, 1.0))
    p.add_detection(980 * MS, True, 0.8, (10.0, 10.0, 20.0, 20.0))
    for t in (1010, 990, 400, 600, 499, 1000):   # gaze out of order too
        p.add_gaze(t * MS, float(t), float(t))
    # Gaze and detections have passed 1000 ms: the frame is complete before max_wait_s.
    [(t, frame, content)] = p.ready(wall_s=0.01)
    assert (t, frame) == (1000 * MS, 'frame')
    p2 = OverlayPairing()
    p2.add_frame(1000 * MS, 'f', 0.0)
    p2.add_gaze(999 * MS, 1.0, 1.0)
    p2.add_detection(999 * MS, False, 0.1, None)
    assert p2.ready(0.01) == []          # gaze and detections not yet past the frame
    assert len(p2.ready(0.31)) == 1      # waited max_wait_s: drawn with what arrived
    assert content.detected is True and content.score == pytest.approx(0.8)
    assert content.box == (10.0, 10.0, 20.0, 20.0)
    np.testing.assert_array_equal(content.trail[:, 0], [600.0, 990.0, 1000.0])
    assert content.gaze == (1000.0, 1000.0)


def test_pairing_waits_and_ages() -> None:
    p = OverlayPairing(trail_s=0.5, max_wait_s=0.3, detection_max_age_s=0.1)
    p.add_detection(100 * MS, True, 0.5, (1.0, 2.0, 3.0, 4.0))
    p.add_frame(500 * MS, 'a', wall_s=0.0)
    p.add_gaze(501 * MS, math.nan, math.nan)
    assert p.ready(0.1) == []    # detections (stamped per evaluation) not past 500 ms yet
    p.add_detection(520 * MS, False, 0.1, None)
    [(t, frame, content)] = p.ready(0.1)
    assert (t, frame) == (500 * MS, 'a')
    assert content.detected is None   # the one before is 400 ms old: more than 0.1 s
    assert content.gaze is None       # the newest sample is invalid (a blink)
    legacy = OverlayPairing(wait_for_detections=False)
    legacy.add_frame(10 * MS, 'b', 0.0)
    legacy.add_gaze(11 * MS, 5.0, 5.0)
    assert len(legacy.ready(0.0)) == 1   # legacy boxes come only when detected: no wait


def test_pairing_holds_at_most_max_frames() -> None:
    p = OverlayPairing(max_frames=3)
    for k in range(5):
        p.add_frame(k * MS, k, 0.0)
    assert p.pending == 3 and p.dropped_frames == 2
    assert [f for _, f, _ in p.ready(0.0, flush=True)] == [2, 3, 4]


def test_render_scene() -> None:
    img = render_scene(64, 48, (10.2, 5.0, 30.0, 20.0))
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert tuple(img[0, 0]) == BACKGROUND and tuple(img[40, 60]) == BACKGROUND
    assert tuple(img[5, 10]) == OBJECT_EDGE and tuple(img[12, 20]) == OBJECT_FILL
    assert tuple(img[20, 20]) == BACKGROUND   # x2, y2 exclusive
    assert (render_scene(8, 8, (math.nan, 0, 1, 1)) == BACKGROUND).all(axis=2).all()
    assert (render_scene(8, 8, (20, 20, 30, 30)) == BACKGROUND).all(axis=2).all()


def test_replay_scene_video_through_the_overlay(tmp_path) -> None:
    """A bag replayed with its synthetic scene: the overlay draws the bag's gaze on it."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image

    from gaze_object_detector.bags import format as bag_format
    from gaze_object_detector.data.simulate.simulation import simulate_recording
    from gaze_object_detector.ros.bag_player import BagPlayer
    from gaze_object_detector.ros.overlay_node import SceneOverlay
    from gaze_object_detector.ros.scene_video import SyntheticSceneVideo

    rec = simulate_recording('lean', 's1', seed=3, minutes=0.1)
    path = bag_format.write_bag(rec, tmp_path)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 13) % 80 + 101)
    got: list[Image] = []
    try:
        player_node = rclpy.create_node('replayer', context=context)   # not spun
        # A loaded test machine may draw slowly: let frames wait for their gaze.
        overlay = SceneOverlay(context=context, parameter_overrides=[
            Parameter('max_wait_s', value=5.0)])
        io = rclpy.create_node('collector', context=context)
        io.create_subscription(Image, 'scene_overlay', got.append, 100)
        executor = SingleThreadedExecutor(context=context)
        for node in (overlay, io):
            executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        scene = SyntheticSceneVideo(player_node, rec.width, rec.height)
        with BagPlayer(path, player_node, rate=1.0) as player:
            assert player.wait_for_subscribers(1, 20.0, topics=['/gaze'])
            deadline = time.monotonic() + 20
            while scene.publisher.compressed.get_subscription_count() < 1:
                assert time.monotonic() < deadline, 'the overlay did not subscribe'
                time.sleep(0.01)
            player.play(on_publish=scene.on_publish)
        deadline = time.monotonic() + 20
        while len(got) < 20 or overlay.pairing.pending:
            assert time.monotonic() < deadline, f'{len(got)} overlay frames'
            time.sleep(0.02)
        assert scene.publisher.published == len(rec.frame_t)
        boxes = dict(zip(rec.box_t.tolist(), rec.boxes.tolist()))
        hits = checked = 0
        for msg in got:
            t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert t in set(rec.frame_t.tolist()) and (msg.width, msg.height) == (
                rec.width, rec.height)
            rgb = codec.to_rgb(msg.data, msg.width, msg.height, msg.step, msg.encoding)
            assert abs(rgb[-1, -1].astype(int) - BACKGROUND).max() <= 4   # the grey scene
            if t in boxes:
                x1, y1, x2, y2 = (int(round(v)) for v in boxes[t])
                inside = rgb[y1 + 5:y2 - 5, x1 + 5:x2 - 5].reshape(-1, 3).astype(int)
                assert (abs(inside - OBJECT_FILL).max(axis=1) <= 8).any()
            i = int(np.searchsorted(rec.gaze_t, t, side='right')) - 1
            x, y = rec.gaze_xyz[i, :2]
            if i >= 0 and np.isfinite(x) and 0 <= x < rec.width and 0 <= y < rec.height:
                checked += 1
                hits += tuple(rgb[int(y), int(x)]) == GAZE
        assert checked and hits >= 0.8 * checked, (hits, checked)
    finally:
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('command', [
    ['-m', 'gaze_object_detector.ros.overlay_node'],
    ['-m', 'gaze_object_detector.cli.main', 'overlay']])
def test_overlay_bad_parameter_is_one_fatal_line(command: list[str]) -> None:
    import subprocess
    import sys

    env = dict(os.environ, ROS_DOMAIN_ID=str(os.getpid() % 80 + 101))
    proc = subprocess.run([sys.executable, *command, '--ros-args', '-p', 'trail_s:=-1.0'],
                          env=env, capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1 and out.count('[FATAL]') == 1 and 'trail_s' in out, out
    assert 'Traceback' not in out


def test_overlay_node_reads_rgb8_and_mono8_and_survives_bad_images() -> None:
    """Raw Image input in each encoding; a bad one is dropped and the node goes on."""
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from gaze_object_detector.ros.overlay_node import SceneOverlay
    from gaze_object_detector.ros.scene_video import image_message

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 17) % 80 + 101)
    got: list[Image] = []
    executor = SingleThreadedExecutor(context=context)
    try:
        overlay = SceneOverlay(context=context)
        io = rclpy.create_node('io', context=context)
        io.create_subscription(Image, 'scene_overlay', got.append, 10)
        pub_img = io.create_publisher(Image, 'scene_image', qos_profile_sensor_data)
        pub_gaze = io.create_publisher(PointStamped, 'gaze', qos_profile_sensor_data)
        for node in (overlay, io):
            executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        deadline = time.monotonic() + 20
        while pub_img.get_subscription_count() < 1 or pub_gaze.get_subscription_count() < 1:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        rgb = _noise(40, 60, 1)
        bad = image_message(rgb, 'rgb8', 1 * MS, 'cam')
        bad.encoding = 'yuv422'
        frames = [bad, image_message(rgb, 'rgb8', 2 * MS, 'cam'),
                  image_message(rgb[:, :, 0], 'mono8', 3 * MS, 'cam')]
        for frame in frames:
            pub_img.publish(frame)
            time.sleep(0.05)
        gaze = PointStamped()
        gaze.header.stamp.nanosec = 10 * MS        # after the frames: they are complete
        gaze.point.x = gaze.point.y = math.nan
        while len(got) < 2 or overlay.bad_frames < 1:
            pub_gaze.publish(gaze)
            assert time.monotonic() < deadline, (len(got), overlay.bad_frames)
            time.sleep(0.05)
        by_stamp = {m.header.stamp.nanosec: m for m in got}
        for t, want in ((2 * MS, rgb), (3 * MS, np.repeat(rgb[:, :, :1], 3, axis=2))):
            m = by_stamp[t]
            out = codec.to_rgb(m.data, m.width, m.height, m.step, m.encoding)
            assert m.encoding == 'bgr8' and m.header.frame_id == 'cam'
            rows = slice(25, 40)   # below the text label: the input as it was
            np.testing.assert_array_equal(out[rows], want[rows])
    finally:
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)


def test_overlay_and_scene_video_need_no_sklearn_scipy_matplotlib() -> None:
    """The overlay node, the scene video and the synthetic scene import with those blocked."""
    import subprocess
    import sys

    code = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('sklearn', 'scipy', 'matplotlib'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import gaze_object_detector.ros.overlay_node, gaze_object_detector.ros.scene_video
import gaze_object_detector.data.simulate.scene, gaze_object_detector.ros.bridges.pupil_core
from gaze_object_detector.render.overlay import draw_overlay, OverlayContent
from hypothesis import given, settings, strategies as st
import numpy as np
draw_overlay(np.zeros((8, 8, 3), np.uint8), OverlayContent(np.zeros((0, 2)), None, None, None))
print('ok')
"""
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == 'ok', proc.stderr


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return (struct.pack('>I', len(data)) + kind + data
            + struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff))


def bad_pngs() -> dict[str, bytes]:
    """Return PNGs Pillow rejects (SyntaxError, DecompressionBombError) or that are too large."""
    import struct
    import zlib

    sig = b'\x89PNG\r\n\x1a\n'
    pixels = zlib.compress(b''.join(b'\0' + b'\x80' * 12 for _ in range(4)))

    def header(w: int, h: int) -> bytes:
        return _png_chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, 8, 2, 0, 0, 0))

    return {'broken PNG': sig + header(4, 4) + _png_chunk(b'IDAT', pixels[:5])
            + b'\0\0\0\x05\x01\x02\x03\x04' + pixels[5:] + b'\0' * 8,
            'DecompressionBombError': sig + header(100000, 100000) + _png_chunk(b'IEND', b''),
            'are not decoded': sig + header(9000, 9000) + _png_chunk(b'IEND', b'')}


def test_decode_guard_turns_every_decoder_failure_into_image_error() -> None:
    """Broken PNG (SyntaxError), DecompressionBombError, a huge header: all ImageError."""
    for words, data in bad_pngs().items():
        with pytest.raises(codec.ImageError, match=words):
            codec.decode_jpeg(data)


def test_trail_far_outside_is_clipped_to_the_image() -> None:
    """A gaze sample at 1e9 px: the trail given to Pillow stays within the image's margin."""
    from gaze_object_detector.render.overlay import trail_runs

    bounds = (-10.0, -10.0, 330.0, 250.0)
    trail = np.array([[40.0, 200.0], [120.0, 200.0], [1e9, 200.0], [120.0, 100.0],
                      [-1e9, -1e9], [math.nan, 0.0], [5.0, 5.0], [6.0, 6.0]])
    runs = trail_runs(trail, bounds)
    assert runs[0][:3] == [(40.0, 200.0), (120.0, 200.0), (330.0, 200.0)]
    assert runs[-1] == [(5.0, 5.0), (6.0, 6.0)]
    for run in runs:
        for x, y in run:
            assert bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3], (x, y)
    scene = np.full((240, 320, 3), 90, np.uint8)
    out = draw_overlay(scene, OverlayContent(trail, (1e9, 1e9), (150.0, 100.0, 1e9, 1e9),
                                             True, 0.9))
    assert tuple(out[200, 300]) == TRAIL and tuple(out[140, 150]) == BOX
    assert tuple(out[100, 200]) == BOX and tuple(out[180, 200]) == (90, 90, 90)


def test_overlay_node_survives_frames_pillow_rejects() -> None:
    """Compressed frames that Pillow rejects are dropped; the next good frame is drawn."""
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage, Image

    from gaze_object_detector.ros.overlay_node import SceneOverlay
    from gaze_object_detector.ros.scene_video import compressed_message

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 17) % 80 + 102)
    got: list[Image] = []
    executor = SingleThreadedExecutor(context=context)
    try:
        overlay = SceneOverlay(context=context)
        io = rclpy.create_node('io', context=context)
        io.create_subscription(Image, 'scene_overlay', got.append, 10)
        pub = io.create_publisher(CompressedImage, 'scene_image/compressed',
                                  qos_profile_sensor_data)
        pub_gaze = io.create_publisher(PointStamped, 'gaze', qos_profile_sensor_data)
        for node in (overlay, io):
            executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() < 1 or pub_gaze.get_subscription_count() < 1:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        bad = list(bad_pngs().values())
        good = codec.encode_jpeg(_noise(40, 60, 3), 90)
        for k, data in enumerate([*bad, good]):
            pub.publish(compressed_message(data, (k + 1) * MS, 'cam'))
            time.sleep(0.05)
        gaze = PointStamped()
        gaze.header.stamp.nanosec = 10 * MS
        gaze.point.x = gaze.point.y = math.nan
        while len(got) < 1 or overlay.bad_frames < len(bad):
            pub_gaze.publish(gaze)
            assert time.monotonic() < deadline, (len(got), overlay.bad_frames)
            time.sleep(0.05)
        assert got[0].header.stamp.nanosec == (len(bad) + 1) * MS
        assert overlay._worker.is_alive()
    finally:
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(data=st.one_of(st.binary(max_size=400),
                      st.tuples(st.sampled_from(['png', 'jpeg']), st.integers(0, 10 ** 6),
                                st.binary(min_size=1, max_size=8))))
def test_fuzz_decode_guard_raises_only_image_error(data) -> None:
    """Random bytes and damaged real PNG / JPEG images: an array, or ImageError, nothing else."""
    if isinstance(data, tuple):
        kind, where, junk = data
        good = bytearray(_encoded(kind))
        at = where % len(good)
        good[at:at + len(junk)] = junk
        data = bytes(good)
    try:
        rgb = codec.decode_jpeg(data)
    except codec.ImageError:
        return
    assert rgb.ndim == 3 and rgb.shape[2] == 3


def _encoded(kind: str) -> bytes:
    import io

    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(_noise(24, 32, 5)).save(out, format=kind.upper())
    return out.getvalue()
