"""The depth fallback at the node, over real DDS: a 3D bundle on gaze without usable depth.

Real rclpy nodes in a private ``rclpy.Context`` each (node_harness.py); the bundles are the
shipped Pupil Invisible pair (gaze_3d, gaze_2d), the gaze a simulated walk whose depth is
taken away (NaN), made constant (a monocular mapper's +-8 %) or kept. The expected answers
are the core :class:`DepthFallback` fed the same samples (proven equal to each bundle's own
detector and to the offline windows in test_depth_fallback.py); with ``fallback_model_path``
'none' (the pre-fallback node) nothing is published for gaze without depth, so each test
fails without the fallback.
"""

from __future__ import annotations

import dataclasses
import math

from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.depth_fallback import DepthFallback
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.errors import BundleError, GazeDetectorError
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.resources import bundle_for, default_bundle_path
from gaze_object_detector.ros.lifecycle_detector import LifecycleGazeObjectDetector
from lifecycle_msgs.msg import Transition
from node_harness import Harness
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from test_lifecycle import Managed

PATH3, PATH2 = bundle_for(1088, 1080, dims=3), bundle_for(1088, 1080, dims=2)


@pytest.fixture(scope='module')
def walk():
    """Simulate 40 s of the walk scenario on Pupil Invisible's camera, with depth."""
    rec = simulate_recording('nodefb', 's4', seed=21, minutes=40 / 60)
    return rec.gaze_t, rec.gaze_xyz


def _expected(t: np.ndarray, xyz: np.ndarray, eval_rate_hz: float) -> list:
    """Return the core fallback's detections of the stream (the node's operating point)."""
    three, two = (OnlineDetector(load_bundle(p), eval_rate_hz=eval_rate_hz)
                  for p in (PATH3, PATH2))
    flt = three.bundle.flag_filter   # the node's min_on_s / min_off_s: the 3D bundle's
    for d in (three, two):
        d.set_operating(-1.0, flt['min_on_s'], flt['min_off_s'])
    fallback = DepthFallback(three, two)
    out = []
    for ti, (x, y, z) in zip(t.tolist(), xyz.tolist()):
        det = fallback.push(ti, x, y, z).detection
        if det is not None:
            out.append((det, fallback.using_fallback))
    return out


def _logs(h: Harness) -> list:
    logs: list[Log] = []
    h.io.create_subscription(Log, '/rosout', logs.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    return logs


def _said(logs: list, h: Harness, text: str) -> int:
    mine = h.namespace.strip('/')
    return sum(text in log.msg for log in logs if mine in log.name)


def _diag(h: Harness) -> dict[str, str]:
    """Spin until a /diagnostics message newer than every sample; return its values."""
    seen = len(h.got['diagnostics'])
    h.spin_until(lambda: len(h.got['diagnostics']) > seen)
    msg = h.got['diagnostics'][-1]
    return {kv.key: kv.value for status in msg.status
            if status.name.startswith(f'{h.namespace}/gaze_object_detector:')
            for kv in status.values}


def _check_scores(h: Harness, expect: list) -> None:
    h.wait_outputs(len(expect))
    assert len(h.got['score']) == len(expect)
    np.testing.assert_allclose([m.data for m in h.got['score']],
                               np.float32([d.score for d, _ in expect]), atol=1e-6)
    assert [m.data for m in h.got['detected']] == [d.detected for d, _ in expect]


@pytest.mark.parametrize('depth', ['nan', 'constant'])
def test_3d_bundle_without_usable_depth_answers_with_the_2d_sibling(harness, walk, depth):
    """Gaze with z NaN or constant: the 2D bundle answers every window, said once and shown."""
    t, xyz = walk[0][:2000], walk[1][:2000].copy()
    if depth == 'nan':
        xyz[:, 2] = math.nan
    else:
        rng = np.random.default_rng(2)
        xyz[:, 2] = 0.58 * (1.0 + rng.uniform(-0.08, 0.08, len(xyz)))
    h = harness(model_path=str(PATH3), fallback_model_path=None, eval_rate_hz=20.0)
    logs = _logs(h)
    assert h.detector.fallback_path == str(PATH2)
    h.feed(t, xyz)
    expect = _expected(t, xyz, 20.0)
    assert len(expect) > 100 and all(fb for _, fb in expect)
    _check_scores(h, expect)
    values = _diag(h)
    assert values['bundle in use'] == '2D fallback'
    assert values['fallback model'] == str(PATH2)
    assert values['windows answered by the 2D fallback'] == str(len(expect))
    reason = 'no depth' if depth == 'nan' else 'constant depth'
    assert reason in values['bundle in use because']
    h.spin_until(lambda: _said(logs, h, 'the 2D bundle') > 0)
    assert _said(logs, h, f'the 2D bundle {PATH2} answers') == 1
    assert _said(logs, h, 'gaze without depth (z NaN) is dropped') == 0


def test_switching_back_when_depth_returns(harness, walk):
    """No depth for 10 s, then the walk's own: the 3D bundle answers again, once said."""
    t, xyz = walk[0], walk[1].copy()
    xyz[:2000, 2] = math.nan
    h = harness(model_path=str(PATH3), fallback_model_path=None, eval_rate_hz=20.0)
    logs = _logs(h)
    for lo in range(0, len(t), 2000):   # within the publishers' history depth
        h.feed(t[lo:lo + 2000], xyz[lo:lo + 2000])
    expect = _expected(t, xyz, 20.0)
    used = [fb for _, fb in expect]
    assert used[0] and not used[-1] and sum(a != b for a, b in zip(used, used[1:])) == 1
    _check_scores(h, expect)
    values = _diag(h)
    assert values['bundle in use'] == '3D'
    assert values['windows answered by the 2D fallback'] == str(sum(used))
    assert 'depth follows the gaze' in values['bundle in use because']
    h.spin_until(lambda: _said(logs, h, 'answers again') > 0)
    assert _said(logs, h, f'the 3D bundle {PATH3} answers again') == 1


def test_without_the_fallback_nothing_is_published_for_gaze_without_depth(harness, walk):
    """fallback_model_path 'none' keeps the old behaviour: every sample dropped, said why."""
    t, xyz = walk[0][:600], walk[1][:600].copy()
    xyz[:, 2] = math.nan
    h = harness(model_path=str(PATH3), fallback_model_path='none', eval_rate_hz=20.0)
    h.feed(t, xyz)
    assert h.detector.fallback is None and h.got['score'] == []
    has_point = np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1])
    assert h.detector.online.counts.no_depth == has_point.sum() > 500
    assert _diag(h)['depth fallback'] == "off (fallback_model_path 'none')"


def test_the_invisible_default_is_2d_and_neon_3d_with_its_fallback(harness):
    h = harness(model_path='', fallback_model_path=None)
    assert h.detector.model_path == str(PATH2) and h.detector.fallback is None
    assert h.detector.get_parameter('model_dims').value == 0
    h = harness(model_path='', fallback_model_path=None, image_width=1600, image_height=1200)
    assert h.detector.model_path == str(bundle_for(1600, 1200, dims=3))
    assert h.detector.fallback_path == str(bundle_for(1600, 1200, dims=2))
    h = harness(model_path='', fallback_model_path=None, image_width=1280, image_height=720)
    assert h.detector.bundle.config.dims == 3
    assert h.detector.fallback_path.endswith('pupil_core_2d.npz')
    assert default_bundle_path() == PATH2


def test_a_bad_fallback_stops_startup(harness, tmp_path):
    for setting, text in ((str(tmp_path / 'missing.npz'), 'fallback bundle'),
                          (str(PATH3), 'must be 2D'),
                          (str(bundle_for(1600, 1200, dims=2)), 'same camera')):
        with pytest.raises(BundleError, match=text):
            harness(model_path=str(PATH3), fallback_model_path=setting)
    with pytest.raises(GazeDetectorError, match='dims=1'):
        harness(model_path='', model_dims=1)


def test_the_managed_node_falls_back_too(harness, walk):
    """Configure and activate the lifecycle node; gaze without depth gets 2D answers."""
    t, xyz = walk[0][:1200], walk[1][:1200].copy()
    xyz[:, 2] = math.nan
    h = harness(factory=LifecycleGazeObjectDetector, model_path=str(PATH3),
                fallback_model_path=None, eval_rate_hz=20.0)
    managed = Managed(h)
    assert managed.transition(Transition.TRANSITION_CONFIGURE)
    assert managed.transition(Transition.TRANSITION_ACTIVATE)
    h.wait_connected()
    h.feed(t, xyz)
    expect = _expected(t, xyz, 20.0)
    _check_scores(h, expect)
    assert _diag(h)['bundle in use'] == '2D fallback'
    assert managed.transition(Transition.TRANSITION_DEACTIVATE)
    assert managed.transition(Transition.TRANSITION_CLEANUP)
    assert h.detector.fallback is None and h.detector.online is None


def test_fallback_counts_match_offline_core(walk):
    """The expected answers used here come from the 2D bundle where the depth is NaN."""
    t, xyz = walk[0][:800], walk[1][:800].copy()
    xyz[:, 2] = math.nan
    expect = _expected(t, xyz, 20.0)
    alone = OnlineDetector(load_bundle(PATH2), eval_rate_hz=20.0)
    flt = load_bundle(PATH3).flag_filter
    alone.set_operating(-1.0, flt['min_on_s'], flt['min_off_s'])
    dets = [d for d in (alone.push(a, *p).detection for a, p in zip(
        t.tolist(), xyz.tolist())) if d is not None]
    assert [d for d, _ in expect] == dets
    assert dataclasses.asdict(dets[0])['samples'] == 100
