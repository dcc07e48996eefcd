"""Integration tests of the detector node with real rclpy over real DDS (loopback).

Each test has its own ``rclpy.Context`` with a domain id derived from the process id and
a unique namespace; a publisher node feeds gaze from a simulated recording into the real
:class:`GazeObjectDetector` and a subscriber collects what comes out. The model is a small
bundle trained once per module on simulated recordings; the expected outputs are that
bundle's offline ``predict`` on the offline windows of the same samples ("online equals
offline" over DDS).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path
import py_compile
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.detector import Detection
from gaze_object_detector.core.errors import BundleError, GazeDetectorError
from gaze_object_detector.core.heatmap import cell_indices, FeatureConfig, featurize_arrays
from gaze_object_detector.core.labels import cxcywh_to_boxes, window_labels
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.training import fit_bundle
from gaze_object_detector.resources import default_bundle_path
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.detector_node import GazeObjectDetector
from geometry_msgs.msg import PointStamped
from node_harness import FRAME, Harness
import numpy as np
import pytest
from rcl_interfaces.msg import Log
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

ROOT = Path(__file__).resolve().parents[1]
CONFIG = FeatureConfig(dims=3, grid=6, window=100)   # 0.5 s windows, 216 cells: fast


# ---------------------------------------------------------------- fixtures: model and data


@pytest.fixture(scope='module')
def bundle_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Train a small KNN + tree bundle on simulated recordings (once per module)."""
    recordings = simulate_recordings(n=4, minutes=1.0, subjects=2, seed=11)
    bundle = fit_bundle(recordings, CONFIG, classifier='knn', regressor='tree')
    return save_bundle(bundle, tmp_path_factory.mktemp('bundle') / 'test_bundle.npz')


@pytest.fixture(scope='module')
def held_out(bundle_path: Path) -> dict:
    """Simulate a held-out recording; predict offline at every valid sample."""
    rec = simulate_recording('held', 's9', seed=99, minutes=0.5)
    bundle = load_bundle(bundle_path)
    valid = cell_indices(rec.gaze_xyz, CONFIG) >= 0
    X, t_first, t_end, _ = featurize_arrays(rec.gaze_t, rec.gaze_xyz, rec.gaze_t[valid],
                                            CONFIG)
    label, truth = window_labels(t_first, t_end, rec.box_t, rec.boxes, rec.width, rec.height)
    score, detected, box = bundle.predict(X)
    # Raw index of the sample that ends each window.
    first = np.flatnonzero(valid)   # window j holds the valid samples first[j..j+T-1]
    assert len(first) - CONFIG.window + 1 == len(label)
    return {'rec': rec, 'bundle': bundle, 'label': label, 'truth': truth,
            'detected': detected, 'box': box, 'first': first}


def _offline(rec: object, lo: int, hi: int, bundle: object) -> tuple:
    """Offline windows and predictions of the raw samples ``lo..hi-1`` fed alone."""
    t, xyz = rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi]
    valid = cell_indices(xyz, CONFIG) >= 0
    X, _, _, _ = featurize_arrays(t, xyz, t[valid], CONFIG)
    score, detected, box = bundle.predict(X)
    ends = np.flatnonzero(valid)[CONFIG.window - 1:] + lo
    return score, detected, box, ends


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - w * h
    return w * h / union if union > 0 else 0.0


# ---------------------------------------------------------------- harness


@pytest.fixture
def harness_factory(harness):
    """Make harnesses from a bundle path and detector parameters."""
    def make(bundle_path: Path | str, **params: object) -> Harness:
        return harness(model_path=str(bundle_path), **params)

    return make


def _assert_online_equals_offline(h: Harness, rec: object, lo: int, hi: int, bundle: object,
                                  first_output: int = 0) -> tuple:
    score, detected, box, ends = _offline(rec, lo, hi, bundle)
    h.wait_outputs(first_output + len(detected))
    got = [m.data for m in h.got['detected'][first_output:]]
    assert got == detected.tolist()
    if np.isfinite(score).all():   # a model with a score publishes it at every evaluation
        h.spin_until(lambda: len(h.got['score']) >= first_output + len(score))
        scores = [m.data for m in h.got['score'][first_output:first_output + len(score)]]
        np.testing.assert_allclose(scores, score.astype(np.float32), rtol=1e-6, atol=1e-6)
    n_prev_boxes = sum(m.data for m in h.got['detected'][:first_output])
    expect = cxcywh_to_boxes(box[detected], rec.width, rec.height)
    polygons = h.got['polygon'][n_prev_boxes:]
    rois = h.got['roi'][n_prev_boxes:]
    assert len(polygons) == len(rois) == len(expect)
    stamps = rec.gaze_t[ends[detected]]
    for poly, roi, (x1, y1, x2, y2), t in zip(polygons, rois, expect, stamps):
        xs = [p.x for p in poly.polygon.points]
        ys = [p.y for p in poly.polygon.points]
        np.testing.assert_allclose([min(xs), min(ys), max(xs), max(ys)], [x1, y1, x2, y2],
                                   atol=1e-3)
        assert abs(roi.x_offset - x1) <= 0.5 and abs(roi.y_offset - y1) <= 0.5
        assert abs(roi.x_offset + roi.width - x2) <= 1 and abs(roi.y_offset + roi.height - y2) <= 1
        assert 0 <= roi.x_offset and roi.x_offset + roi.width <= rec.width
        assert 0 <= roi.y_offset and roi.y_offset + roi.height <= rec.height
        assert poly.header.frame_id == FRAME
        assert poly.header.stamp.sec * 1_000_000_000 + poly.header.stamp.nanosec == t
    return score, detected, box, ends


def _segment(data: dict, j: int, n_windows: int) -> tuple[int, int]:
    """Raw sample range whose windows, fed alone, are windows j-n_windows+1 .. j."""
    first = data['first']
    return int(first[j - n_windows + 1]), int(first[j + CONFIG.window - 1]) + 1


def _positive(data: dict) -> int:
    """Find a window whose fixation lies in the true box, detected with a box around it."""
    rec = data['rec']
    pred = cxcywh_to_boxes(data['box'], rec.width, rec.height)
    truth = cxcywh_to_boxes(np.nan_to_num(data['truth']), rec.width, rec.height)
    for j in range(len(data['label']) - 1, 200, -1):
        if not (data['label'][j] and data['detected'][j]):
            continue
        last = rec.gaze_xyz[data['first'][j + CONFIG.window - 20:j + CONFIG.window]]
        gx, gy = np.median(last[:, 0]), np.median(last[:, 1])
        inside = [b[0] <= gx <= b[2] and b[1] <= gy <= b[3] for b in (pred[j], truth[j])]
        if all(inside) and _iou(pred[j], truth[j]) >= 0.3:
            return j
    pytest.fail('the fixture model finds no object window with IoU >= 0.3 around the gaze')


def _negative(data: dict) -> int:
    """Find a window without an object that the fixture model rejects (and its past)."""
    for j in range(len(data['label']) - 1, 200, -1):
        if not data['label'][j] and not data['detected'][j - 80:j + 1].any():
            return j
    pytest.fail('the fixture model rejects no no-object window')


# ---------------------------------------------------------------- tests


def test_fixation_on_object_is_detected_with_its_box(harness_factory, bundle_path, held_out):
    rec, j = held_out['rec'], _positive(held_out)
    lo, hi = _segment(held_out, j, 81)
    h = harness_factory(bundle_path)
    h.publish(rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi])
    _assert_online_equals_offline(h, rec, lo, hi, held_out['bundle'])
    # The last window is the known one: detected, with a box around the fixation.
    assert h.got['detected'][-1].data is True
    roi = h.got['roi'][-1]
    truth = cxcywh_to_boxes(held_out['truth'][j], rec.width, rec.height)[0]
    got = np.array([roi.x_offset, roi.y_offset, roi.x_offset + roi.width,
                    roi.y_offset + roi.height], float)
    assert _iou(got, truth) >= 0.29
    gaze = rec.gaze_xyz[hi - 20:hi]
    gaze = gaze[np.isfinite(gaze).all(axis=1)]
    gx, gy = np.median(gaze[:, 0]), np.median(gaze[:, 1])
    assert got[0] <= gx <= got[2] and got[1] <= gy <= got[3]
    # The stamped box carries the newest sample's stamp and the input frame.
    poly = h.got['polygon'][-1]
    newest = rec.gaze_t[held_out['first'][j + CONFIG.window - 1]]
    assert poly.header.stamp.sec * 1_000_000_000 + poly.header.stamp.nanosec == newest
    assert poly.header.frame_id == FRAME


def test_scan_without_object_is_not_detected(harness_factory, bundle_path, held_out):
    rec, j = held_out['rec'], _negative(held_out)
    lo, hi = _segment(held_out, j, 81)
    h = harness_factory(bundle_path)
    h.publish(rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi])
    _assert_online_equals_offline(h, rec, lo, hi, held_out['bundle'])
    assert [m.data for m in h.got['detected']] == [False] * 81
    assert h.got['polygon'] == [] and h.got['roi'] == []


def test_eval_rate_is_in_message_time(harness_factory, bundle_path, held_out):
    rec, bundle = held_out['rec'], held_out['bundle']
    lo, hi = _segment(held_out, len(held_out['label']) - 10, 400)
    h = harness_factory(bundle_path)
    client = AsyncParameterClient(h.io, f'{h.namespace}/gaze_object_detector')
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([Parameter('eval_rate_hz', value=20.0)])
    h.spin_until(future.done)
    assert future.result().results[0].successful
    # Published as fast as possible: the rate follows the stamps, not the wall clock.
    h.publish(rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi])
    score, detected, box, ends = _offline(rec, lo, hi, bundle)
    keep, last = [], None
    for k, t in enumerate(rec.gaze_t[ends]):
        if last is None or t - last >= 50_000_000:
            keep.append(k)
            last = t
    gaps = np.diff(rec.gaze_t[ends[keep]]) / 1e9   # >= 50 ms; longer only across NaN runs
    assert gaps.min() >= 0.05 and np.median(gaps) < 0.06 and len(keep) > 20
    h.wait_outputs(len(keep))
    h.feed(rec.gaze_t[hi:hi + 1], rec.gaze_xyz[hi:hi + 1])  # a sync point: all were taken
    assert [m.data for m in h.got['detected']][:len(keep)] == detected[keep].tolist()
    assert h.detector.online.counts.evaluations in (len(keep), len(keep) + 1)


def test_parameters_are_validated_and_enable_service(harness_factory, bundle_path,
                                                     held_out):
    h = harness_factory(bundle_path)
    client = AsyncParameterClient(h.io, f'{h.namespace}/gaze_object_detector')
    assert client.wait_for_services(timeout_sec=10.0)

    def set_one(name: str, value: object):
        future = client.set_parameters([Parameter(name, value=value)])
        h.spin_until(future.done)
        return future.result().results[0]

    for name, value in (('min_fill', 1.5), ('min_fill', -0.1), ('eval_rate_hz', -1.0),
                        ('eval_rate_hz', math.inf), ('reset_gap_s', math.nan),
                        ('eval_rate_hz', 5), ('enabled', 'yes'),
                        ('model_path', '/tmp/other.npz'), ('image_width', 640),
                        ('publish_legacy', False)):
        result = set_one(name, value)
        assert not result.successful, (name, value)
        assert result.reason, (name, value)
    assert h.detector.min_fill == 1.0 and h.detector.eval_rate_hz == 0.0
    assert set_one('min_fill', 0.5).successful and h.detector.min_fill == 0.5
    assert set_one('publish_heatmap', True).successful

    # Disabled through the service: the window fills but nothing is evaluated.
    srv = h.io.create_client(SetBool, f'{h.namespace}/gaze_object_detector/enable')
    assert srv.wait_for_service(timeout_sec=10.0)
    future = srv.call_async(SetBool.Request(data=False))
    h.spin_until(future.done)
    assert future.result().success
    assert h.detector.get_parameter('enabled').value is False
    rec = held_out['rec']
    lo, hi = _segment(held_out, _positive(held_out), 30)
    h.feed(rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi])
    assert h.detector.online.counts.evaluations == 0 and len(h.detector.heatmap) == CONFIG.window
    future = srv.call_async(SetBool.Request(data=True))
    h.spin_until(future.done)
    assert future.result().success
    h.publish(rec.gaze_t[hi:hi + 5], rec.gaze_xyz[hi:hi + 5])
    valid = int((cell_indices(rec.gaze_xyz[hi:hi + 5], CONFIG) >= 0).sum())
    assert valid > 0
    h.wait_outputs(valid)
    h.spin_until(lambda: len(h.got['image']) >= valid)
    # The heatmap image is the last window's counts (rows y, columns x), peak 255.
    image = h.got['image'][-1]
    assert (image.encoding, image.width, image.height) == ('mono8', 6, 6)
    window = rec.gaze_xyz[:hi + 5][cell_indices(rec.gaze_xyz[:hi + 5], CONFIG) >= 0][-100:]
    counts = np.zeros((6, 6))
    ix = np.clip(np.floor(window[:, 0] / rec.width * 6), 0, 5).astype(int)
    iy = np.clip(np.floor(window[:, 1] / rec.height * 6), 0, 5).astype(int)
    np.add.at(counts, (iy, ix), 1)
    expect = (counts * (255.0 / counts.max())).astype(np.uint8)
    np.testing.assert_array_equal(np.frombuffer(bytes(image.data), np.uint8).reshape(6, 6),
                                  expect)


#: (parameter, value, accepted) at the ends of every run-time parameter's declared range
#: and just inside it; the rejected ones are inside the declared range but unusable (issue
#: 10 item 1: 1e-300 Hz overflowed the schedule; a 1 ms reset gap reset at every sample).
EXTREMES = (
    ('eval_rate_hz', 1e-300, False), ('eval_rate_hz', 5e-4, False),
    ('eval_rate_hz', 1e-3, True), ('eval_rate_hz', 1e4, True), ('eval_rate_hz', 0.0, True),
    ('min_fill', 0.0, True), ('min_fill', 1.0, True),
    ('reset_gap_s', 1e-300, False), ('reset_gap_s', 0.001, False),
    ('reset_gap_s', 0.025, True), ('expected_rate_hz', 1.0, False),
    ('reset_gap_s', 3600.0, True), ('expected_rate_hz', 1.0, True),
    ('expected_rate_hz', 1e5, True), ('reset_gap_s', 0.0, True),
    ('expected_rate_hz', 200.0, True), ('publish_heatmap', True, True),
    ('publish_heatmap', False, True), ('enabled', True, True),
)


def test_every_parameter_extreme_keeps_the_node_answering_and_publishing(
        harness_factory, bundle_path, held_out):
    """Drive each run-time parameter to its extremes over DDS; the node answers, publishes."""
    h = harness_factory(bundle_path)
    client = AsyncParameterClient(h.io, f'{h.namespace}/gaze_object_detector')
    assert client.wait_for_services(timeout_sec=10.0)
    rec = held_out['rec']
    lo, hi = _segment(held_out, _positive(held_out), 20)
    t, xyz = rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi]
    for k, (name, value, accepted) in enumerate(EXTREMES):
        future = client.set_parameters([Parameter(name, value=value)])
        h.spin_until(future.done)
        result = future.result().results[0]
        assert result.successful is accepted, (name, value, result.reason)
        if not accepted:
            assert name in result.reason and 'use' in result.reason, result.reason
            continue
        assert getattr(h.detector, name) == value
        # Each step 4000 s later (beyond any reset gap): a fresh window must be published.
        before = len(h.got['detected'])
        h.feed(t + (k + 1) * 4000 * 1_000_000_000, xyz)
        h.wait_outputs(before + 1)
        got = client.get_parameters([name])
        h.spin_until(got.done)
        assert got.result().values[0] is not None
    assert h.detector.online.eval_rate_hz == 0.0 and h.detector.online.reset_gap_s == 0.0


@pytest.mark.parametrize('overrides', [
    {'image_width': 1, 'image_height': 65535, 'allow_resolution_mismatch': True},
    {'image_width': 65535, 'image_height': 1, 'publish_legacy': False,
     'allow_resolution_mismatch': True}], ids=['low', 'high'])
def test_read_only_parameter_extremes_start_and_publish(harness_factory, bundle_path,
                                                        held_out, overrides):
    """The read-only parameters at their declared ends: the node starts and publishes."""
    h = harness_factory(bundle_path, min_fill=0.0, **overrides)
    rec = held_out['rec']
    # Fed slowly enough for depth 1: one sample per spin, until an evaluation is published.
    key = 'detections' if not overrides.get('publish_legacy', True) else 'detected'
    if key == 'detections':
        _need_vision_msgs()
    for k in range(200):
        h.feed(rec.gaze_t[k:k + 1], rec.gaze_xyz[k:k + 1])
        if h.got[key]:
            break
    h.spin_until(lambda: len(h.got[key]) >= 1)
    assert h.detector.online.counts.evaluations >= 1


def test_nan_bursts_time_jumps_and_bad_messages_are_survived(harness_factory, bundle_path,
                                                             held_out):
    rec, bundle = held_out['rec'], held_out['bundle']
    lo, hi = _segment(held_out, _positive(held_out), 81)
    t, xyz = rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi]
    n_out = len(_offline(rec, lo, hi, bundle)[1])
    assert (t[-1] - t[0]) > 0.6e9   # replaying from the start jumps back beyond the window
    h = harness_factory(bundle_path)
    h.feed(t, xyz)
    # A burst of NaN / inf gaze: dropped and counted; then time goes backwards (a loop).
    burst_t = t[-1] + 5_000_000 * np.arange(1, 61)
    burst = np.full((60, 3), np.nan)
    burst[::3, 0] = np.inf
    h.feed(burst_t, burst)
    h.publish(t, xyz)
    _assert_online_equals_offline(h, rec, lo, hi, bundle, first_output=n_out)
    # A forward gap of 10 s, with a late (out-of-order) sample, a malformed stamp and a
    # 10,000-character frame_id inside: all are dropped, so the answers still equal the
    # offline ones.
    shifted = t + 10_000_000_000
    h.publish(shifted[:50], xyz[:50])
    bad = PointStamped()
    bad.header.stamp.sec, bad.header.stamp.nanosec = 1, 2_000_000_000
    h.pub.publish(bad)
    h.sent += 1
    long_frame = PointStamped()   # a frame_id over core.strings' limit: dropped, counted
    long_frame.header.stamp.sec, long_frame.header.stamp.nanosec = divmod(
        int(shifted[49]) + 1_000_000, 1_000_000_000)
    long_frame.header.frame_id = 'f' * 10_000
    h.pub.publish(long_frame)
    h.sent += 1
    late = PointStamped()
    late.header.stamp.sec, late.header.stamp.nanosec = divmod(int(shifted[49]) - 1_000_000,
                                                              1_000_000_000)
    late.point.x, late.point.y, late.point.z = 5.0, 5.0, 9.0
    h.pub.publish(late)
    h.sent += 1
    h.publish(shifted[50:], xyz[50:])
    before = len(h.got['detected'])
    h.wait_outputs(before + n_out)
    assert [m.data for m in h.got['detected'][before:]] == \
        [m.data for m in h.got['detected'][n_out:2 * n_out]]
    stats, online = h.detector.stats, h.detector.online
    n_bad = int((cell_indices(xyz, CONFIG) < 0).sum())
    assert (online.counts.resets, stats.malformed, online.counts.out_of_order) == (2, 2, 1)
    assert online.counts.invalid == 60 + 3 * n_bad
    assert stats.received == 3 * len(t) + 60 + 3
    # /diagnostics reports the same counters (1 Hz steady timer).
    h.spin_until(lambda: any(_diag(m, h.namespace).get('window resets') == '2'
                             for m in h.got['diagnostics']))
    values = [_diag(m, h.namespace) for m in h.got['diagnostics']
              if _diag(m, h.namespace).get('window resets') == '2']
    assert values[-1]['invalid samples dropped (NaN/inf)'] == str(online.counts.invalid)
    assert values[-1]['malformed messages dropped'] == '2'
    assert values[-1]['model'] == str(bundle_path)


def test_unstamped_gaps_and_extreme_values_are_counted(harness_factory, bundle_path):
    """Stamp 0 is counted, timeline gaps are reported as missed samples, 1e308 is binned."""
    h = harness_factory(bundle_path, min_fill=0.0)
    assert h.detector.lost_event_registered
    h.feed(np.zeros(3, np.int64), np.tile([500.0, 500.0, 2.0], (3, 1)))   # unstamped
    t = 10 * 1_000_000_000 + 5_000_000 * np.array([0, 1, 2, 12, 13])   # 9 samples missing
    xyz = np.array([[500.0, 500.0, 1e308], [1e308, -1e308, 2.0], [500.0, 500.0, 2.0],
                    [500.0, 500.0, 2.0], [500.0, 500.0, 2.0]])
    h.feed(t, xyz)
    stats, online = h.detector.stats, h.detector.online
    assert stats.unstamped == 3 and online.counts.missed == 9
    assert online.counts.invalid == 0 and stats.malformed == 0   # 1e308 clamped as offline
    h.spin_until(lambda: any(_diag(m, h.namespace).get('samples missing (gaps in stamps)')
                             == '9' for m in h.got['diagnostics']))
    values = [_diag(m, h.namespace) for m in h.got['diagnostics']][-1]
    assert values['unstamped samples (stamp 0)'] == '3'
    assert values['messages lost (transport event)'] == '0'
    assert values['expected input rate (Hz)'] == '200'


def _diag(msg: DiagnosticArray, namespace: str) -> dict[str, str]:
    return {kv.key: kv.value for status in msg.status
            if status.name.startswith(f'{namespace}/gaze_object_detector:')
            for kv in status.values}


def test_resets_and_gaze_without_depth_reach_the_log_over_dds(harness_factory, bundle_path):
    """What push reports for a sample reaches /rosout: the reset and its jump, no depth."""
    h = harness_factory(bundle_path, min_fill=0.0)
    logs: list[Log] = []
    h.io.create_subscription(Log, '/rosout', logs.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    t = 10 * 1_000_000_000 + 5_000_000 * np.arange(3)
    h.feed(t, np.array([[500.0, 500.0, 2.0], [500.0, 500.0, math.nan], [500.0, 500.0, 2.0]]))
    h.feed(t[-1:] - 3_000_000_000, np.array([[500.0, 500.0, 2.0]]))   # 3 s back: a reset
    mine = h.namespace.strip('/')

    def logged(text: str) -> bool:
        return any(text in log.msg for log in logs if mine in log.name)

    h.spin_until(lambda: logged('gaze without depth (z NaN) is dropped')
                 and logged('gaze time went backwards by 3.000 s'))
    assert logged('window reset (1 so far)')
    online = h.detector.online
    assert (online.counts.resets, online.counts.no_depth, online.counts.evaluations) == \
        (1, 1, 3)
    h.spin_until(lambda: any(_diag(m, h.namespace).get('window resets') == '1'
                             for m in h.got['diagnostics']))
    values = [_diag(m, h.namespace) for m in h.got['diagnostics']][-1]
    assert values['of them without depth (3D model)'] == '1'


def test_bad_bundle_or_parameters_stop_startup(tmp_path, bundle_path):
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'not a bundle at all')
    digest = hashlib.sha256(corrupt.read_bytes()).hexdigest()
    (tmp_path / 'corrupt.npz.sha256').write_text(f'{digest}  corrupt.npz\n')
    missing = tmp_path / 'missing.npz'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 7 + 95) % 90 + 1)
    try:
        for path in (missing, corrupt):
            with pytest.raises(BundleError, match=path.name):
                GazeObjectDetector(context=context, parameter_overrides=[
                    Parameter('model_path', value=str(path))])
        # Bad start-up parameters (e.g. -p min_fill:=2.0, -p eval_rate_hz:=5) are one clear
        # error too, naming the parameter and what is allowed.
        for name, value, allowed in (('min_fill', 2.0, r'\[0, 1\]'),
                                     ('eval_rate_hz', 5, 'a float'),
                                     ('eval_rate_hz', 1e-300, r'0.001, 10000\]')):
            with pytest.raises(GazeDetectorError, match=f'parameter {name}.*{allowed}'):
                GazeObjectDetector(context=context, parameter_overrides=[
                    Parameter('model_path', value=str(bundle_path)),
                    Parameter(name, value=value)])
    finally:
        rclpy.try_shutdown(context=context)
    # The real entry points: the node's main() and the CLI command, one clear error, exit 1.
    env = dict(os.environ, ROS_DOMAIN_ID=str((os.getpid() * 7 + 96) % 90 + 1),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    node, cli = 'gaze_object_detector.ros.detector_node', 'gaze_object_detector.cli.main'
    cases = ((node, [], f'model_path:={missing}', str(missing)),
             (cli, ['detector'], f'model_path:={corrupt}', str(corrupt)),
             (node, [], 'eval_rate_hz:=1e-300', 'eval_rate_hz=1e-300: use 0'),
             (cli, ['detector'], 'reset_gap_s:=0.001', 'reset_gap_s=0.001: use 0'))
    runs = [subprocess.Popen([sys.executable, '-m', module, *cmd, '--ros-args', '-p', arg,
                              '-p', f'model_path:={bundle_path}'] if 'model' not in arg else
                             [sys.executable, '-m', module, *cmd, '--ros-args', '-p', arg],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for module, cmd, arg, _ in cases]
    for run, (_, _, _, named) in zip(runs, cases):
        out, err = run.communicate(timeout=120)
        assert run.returncode == 1, err
        assert err.count('cannot start') == 1 and named in err, err
        assert '[FATAL]' in err and 'Traceback' not in err + out


def test_params_file_and_launch_file(tmp_path, bundle_path):
    import yaml

    config = ROOT / 'config' / 'detector.yaml'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=(os.getpid() * 7 + 97) % 90 + 1,
               args=['--ros-args', '--params-file', str(config), '-p',
                     f'model_path:={bundle_path}'])
    try:
        node = GazeObjectDetector(context=context, namespace='/robot1')
        values = yaml.safe_load(config.read_text())['/**/gaze_object_detector']
        values = {**values['ros__parameters'], 'model_path': str(bundle_path)}
        for name, value in values.items():
            assert node.get_parameter(name).value == value, name
        assert node.get_parameter('image_width').value == CONFIG.width
        assert node.get_parameter('image_height').value == CONFIG.height
        node.destroy_node()
        # model_path '' is the shipped default bundle.
        node = GazeObjectDetector(context=context, namespace='/robot2',
                                  parameter_overrides=[Parameter('model_path', value='')])
        assert node.model_path == str(default_bundle_path())
        assert node.get_parameter('image_width').value == node.bundle.config.width
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    py_compile.compile(str(ROOT / 'launch' / 'detector.launch.py'),
                       cfile=str(tmp_path / 'launch.pyc'), doraise=True)


# ---------------------------------------------------------------- detections (vision_msgs)


def _need_vision_msgs() -> None:
    """Skip without vision_msgs, unless the run requires it (scripts/test.sh builds it)."""
    if not conversions.VISION_MSGS:
        if os.environ.get('GAZE_TEST_REQUIRE_VISION_MSGS'):
            pytest.fail('vision_msgs does not import: run scripts/test.sh (it builds '
                        'test/interfaces/ with scripts/build_test_interfaces.sh)')
        pytest.skip('vision_msgs is not importable (scripts/test.sh builds a stand-in)')


def _stamp(msg: object) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize('legacy', [True, False], ids=['with_legacy', 'stamped_only'])
def test_detections_are_stamped_one_per_evaluation(harness_factory, bundle_path, held_out,
                                                   legacy):
    _need_vision_msgs()
    rec, j = held_out['rec'], _positive(held_out)
    lo, hi = _segment(held_out, j, 81)
    h = harness_factory(bundle_path, publish_legacy=legacy)
    assert bool(h.io.count_publishers(f'{h.namespace}/object_detected')) is legacy
    assert h.io.count_publishers(f'{h.namespace}/detections') == 1
    h.publish(rec.gaze_t[lo:hi], rec.gaze_xyz[lo:hi])
    score, detected, box, ends = _offline(rec, lo, hi, held_out['bundle'])
    h.spin_until(lambda: len(h.got['detections']) >= len(detected))
    got = h.got['detections']
    assert len(got) == len(detected) and detected.any() and not detected.all()
    corners = cxcywh_to_boxes(box, rec.width, rec.height)
    for msg, t, found, s, (x1, y1, x2, y2) in zip(got, rec.gaze_t[ends], detected, score,
                                                  corners):
        assert _stamp(msg) == t and msg.header.frame_id == FRAME
        assert len(msg.detections) == int(found)
        if not found:
            continue
        det = msg.detections[0]
        assert _stamp(det) == t and det.header.frame_id == FRAME
        assert det.bbox.center.theta == 0.0
        np.testing.assert_allclose(
            [det.bbox.center.position.x, det.bbox.center.position.y, det.bbox.size_x,
             det.bbox.size_y], [(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1], atol=1e-6)
        assert [r.hypothesis.class_id for r in det.results] == ['object']
        assert det.results[0].hypothesis.score == pytest.approx(s, abs=1e-9)
    if legacy:   # the same decisions as the legacy Bool, in the same order
        h.wait_outputs(len(detected))
        assert [m.data for m in h.got['detected']] == [bool(len(m.detections)) for m in got]
    else:
        assert h.got['detected'] == [] and h.got['polygon'] == []


def test_detection_message_reads_back_through_cdr():
    """A filled Detection2DArray, serialized by rclpy, reads back as the Detection."""
    _need_vision_msgs()
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message

    messages = conversions.DetectionMessages()
    for det in (Detection(1, 0, True, 0.25, (1.5, 2.0, 30.0, 41.0), 100),
                Detection(1, 0, False, 0.1, None, 100),
                Detection(1, 0, True, math.nan, (0.0, 0.0, 1088.0, 1080.0), 3)):
        for frame in ('scene_camera', '', 'a_frame_of_17_chr'):
            raw = serialize_message(messages.fill(det, Time(sec=12345, nanosec=678), frame))
            msg = deserialize_message(raw, conversions.Detection2DArray)
            t, frame_id, found, score, box = conversions.detection_from_array(msg)
            assert (t, frame_id, found) == (12345 * 1_000_000_000 + 678, frame,
                                            det.box is not None)
            if det.box is not None:
                np.testing.assert_allclose(box, det.box, atol=1e-9)
                assert score == pytest.approx(det.score, nan_ok=True)


# ---------------------------------------------------------------- robot entry points

#: Imports a robot does not need, per entry point. The node does not block scipy yet:
#: core/heatmap.py still imports scipy.sparse (being removed in core; then add it here).
BLOCKED = {'detector': ('sklearn', 'matplotlib', 'scipy'),
           'replay': ('sklearn', 'matplotlib', 'scipy')}
#: Run before the entry point: imports of BLOCKED fail; rclpy.init reports the discovery
#: range it is called with (RANGE=...) and, with STOP_AT_INIT set, exits there.
PRELUDE = """
import importlib.abc, os, sys
import rclpy
BLOCKED = {blocked!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ImportError('blocked on a robot: ' + name)
        return None
sys.meta_path.insert(0, Block())
_init = rclpy.init
def init(*args, **kwargs):
    print('RANGE=' + os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '<unset>'), flush=True)
    if os.environ.get('STOP_AT_INIT'):
        sys.exit(3)
    return _init(*args, **kwargs)
rclpy.init = init
"""
ENTRY = {'detector': 'from gaze_object_detector.ros.detector_node import main; '
                     'sys.exit(main(sys.argv[1:]))',
         'replay': 'from gaze_object_detector.cli.ros import replay_main; replay_main()'}


def _entry(name: str, args: list[str], env: dict[str, str]) -> subprocess.Popen:
    prelude = PRELUDE.format(blocked=BLOCKED[name])
    return subprocess.Popen([sys.executable, '-c', prelude + ENTRY[name], *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_node_and_replay_leave_the_discovery_range_alone(tmp_path, bundle_path):
    # Unset: the entry points reach rclpy.init without setting it (stopped there: no DDS).
    env = {k: v for k, v in os.environ.items() if k != 'ROS_AUTOMATIC_DISCOVERY_RANGE'}
    env['STOP_AT_INIT'] = '1'
    bag_dir = tmp_path / 'no_bag'
    runs = [_entry('detector', ['--ros-args', '-p', f'model_path:={bundle_path}'], env),
            _entry('replay', [str(bag_dir)], env)]
    for run in runs:
        out, err = run.communicate(timeout=120)
        assert 'RANGE=<unset>' in out, out + err
    # Set by the user: kept as it is (SYSTEM_DEFAULT here, stopped before any traffic).
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    run = _entry('detector', [], env)
    out, err = run.communicate(timeout=120)
    assert 'RANGE=SYSTEM_DEFAULT' in out, out + err


def test_node_and_replay_run_without_sklearn_and_matplotlib_replay_without_scipy(
        tmp_path, bundle_path):
    from gaze_object_detector.bags import format as bag_format

    check = subprocess.run([sys.executable, '-c', PRELUDE.format(blocked=('sklearn',))
                            + 'import sklearn'], capture_output=True, text=True, timeout=60)
    assert check.returncode != 0 and 'blocked on a robot: sklearn' in check.stderr
    rec = simulate_recording('lean', 's1', seed=3, minutes=0.1)
    path = bag_format.write_bag(rec, tmp_path)
    env = dict(os.environ, ROS_DOMAIN_ID=str((os.getpid() * 7 + 98) % 90 + 1),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    node = _entry('detector', ['--ros-args', '-p', f'model_path:={bundle_path}'], env)
    try:
        replay = _entry('replay', [str(path), '--rate', '0', '--wait-for', '0', '--quiet'], env)
        out, err = replay.communicate(timeout=120)
        assert replay.returncode == 0, err
        assert 'blocked' not in err and 'Traceback' not in err
        # The node got up (it logs its model once started) and is still spinning.
        deadline = time.monotonic() + 60
        seen = ''
        while 'model ' not in seen and node.poll() is None and time.monotonic() < deadline:
            seen += node.stderr.readline()
        assert 'model ' in seen and node.poll() is None, seen
        node.send_signal(subprocess.signal.SIGINT)
        out, err = node.communicate(timeout=30)
        assert node.returncode == 0, seen + err
        assert 'blocked' not in seen + err and 'Traceback' not in seen + err
    finally:
        node.kill()
