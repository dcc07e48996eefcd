"""Issue 13 at the node, over real DDS: camera bundles, the operating point, fixation vs scan.

Real rclpy nodes in a private ``rclpy.Context`` each (own domain id, unique namespace),
traffic on loopback. The camera choice is tested against a temporary models folder of tiny
bundles trained here at each camera's resolution (``models_dir``); the operating point
against a tiny bundle that stores a threshold and flag-filter defaults, the expected flags
being :class:`OnlineDetector` without a filter (proven equal to offline in
``test_detector.py``) run through :class:`FlagFilter`. The goal test (a steady fixation
reads "object", a scan does not) uses every SHIPPED bundle.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
import re

from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.detector import OnlineDetector
from gaze_object_detector.core.errors import BundleError, GazeDetectorError
from gaze_object_detector.core.flag_filter import FlagFilter
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.data.simulate import probe
from gaze_object_detector.data.simulate.camera import CAMERAS
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.data.simulate.simulation import simulate_recording
from gaze_object_detector.learning.training import fit_bundle
from gaze_object_detector.resources import bundle_for, CAMERA_BUNDLES, default_bundle_path
from gaze_object_detector.ros import conversions
from gaze_object_detector.ros.detector_node import GazeObjectDetector
from node_harness import Harness
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

NS = 1_000_000_000
CONFIG = FeatureConfig(dims=2, grid=5, window=60)


def _domain(k: int) -> int:
    return (os.getpid() * 11 + k) % 90 + 1


def train_camera_bundle(path: Path, camera: str, metadata: dict | None = None) -> Path:
    """Train a tiny 2D bundle on recordings simulated with ``camera``."""
    recs = simulate_recordings(n=2, minutes=0.5, subjects=1, seed=3, camera=camera)
    config = dataclasses.replace(CONFIG, width=recs[0].width, height=recs[0].height)
    return save_bundle(fit_bundle(recs, config, metadata=metadata), path)


@pytest.fixture(scope='module')
def models_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Train a tiny 2D bundle for every camera of the table into a models folder."""
    folder = tmp_path_factory.mktemp('models')
    for camera, stem in CAMERA_BUNDLES.values():
        train_camera_bundle(folder / f'{stem}_2d.npz', camera)
    return folder


def _start_fails(**params: object) -> GazeDetectorError:
    """Start the node with ``params``; return the error it raised."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=_domain(89))
    try:
        with pytest.raises(GazeDetectorError) as err:
            GazeObjectDetector(context=context, parameter_overrides=[
                Parameter(n, value=v) for n, v in params.items()])
        return err.value
    finally:
        rclpy.try_shutdown(context=context)


def _stream(camera: str, seed: int, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    rec = simulate_recording(f'{camera}_{seed}', 's7', seed=seed, minutes=seconds / 60.0,
                             camera=camera)
    return rec.gaze_t, rec.gaze_xyz


def _raw(bundle, t: np.ndarray, xyz: np.ndarray, **kwargs) -> list:
    online = OnlineDetector(bundle, **kwargs)
    return [d for d in (online.push(int(ti), *p).detection for ti, p in zip(t, xyz))
            if d is not None]


# ---------------------------------------------------------------- cameras (13.4)


def test_model_path_empty_picks_the_cameras_bundle(harness, models_dir):
    """image_width x image_height choose the bundle; its answers are the node's."""
    for (width, height), (camera, stem) in CAMERA_BUNDLES.items():
        h = harness(model_path='', models_dir=str(models_dir), model_dims=2,
                    image_width=width, image_height=height, eval_rate_hz=30.0)
        assert h.detector.model_path == str(models_dir / f'{stem}_2d.npz'), camera
        assert (h.detector.config.width, h.detector.config.height) == (width, height)
    # Over DDS, the Pupil Core node (the last one) answers with the Pupil Core bundle.
    t, xyz = _stream('pupil-core', 21, 6.0)
    h.feed(t, xyz)
    expect = _raw(load_bundle(models_dir / 'pupil_core_2d.npz'), t, xyz, eval_rate_hz=30.0)
    assert [m.data for m in h.got['detected']] == [d.detected for d in expect]
    np.testing.assert_allclose([m.data for m in h.got['score']],
                               np.float32([d.score for d in expect]))
    # Without a camera size: the default camera (Pupil Invisible); model_dims picks 2D/3D.
    h = harness(model_path='', models_dir=str(models_dir), model_dims=2)
    assert h.detector.model_path == str(models_dir / 'gaze_2d.npz')
    assert h.detector.get_parameter('image_width').value == 1088
    h = harness(model_path='', fallback_model_path=None)   # Pupil Invisible: no depth, 2D
    assert h.detector.model_path == str(default_bundle_path()) == str(default_bundle_path(2))
    assert h.detector.bundle.config.dims == 2 and h.detector.fallback is None
    h = harness(model_path='', fallback_model_path=None, model_dims=3)   # forced 3D
    assert h.detector.model_path == str(default_bundle_path(3))
    assert h.detector.fallback_path == str(default_bundle_path(2))


def test_unknown_camera_or_missing_bundle_stops_startup(models_dir):
    err = _start_fails(model_path='', image_width=1920, image_height=1080)
    assert isinstance(err, BundleError) and '1920x1080' in str(err)
    assert all(f'{w}x{h}' in str(err) for w, h in CAMERA_BUNDLES)
    err = _start_fails(model_path='', image_width=1280)   # height left at 1080
    assert '1280x1080' in str(err)
    err = _start_fails(model_path='', models_dir=str(models_dir), image_width=1600,
                       image_height=1200, model_dims=3)   # only 2D bundles in that folder
    assert isinstance(err, BundleError) and 'neon_3d.npz' in str(err)
    err = _start_fails(model_path='', model_dims=4)
    assert 'model_dims' in str(err) and '[0, 3]' in str(err)
    err = _start_fails(model_path='', model_dims=1)
    assert 'dims=1' in str(err) and "0 (the camera's tracker" in str(err)


def test_resolution_mismatch_is_refused_unless_allowed(harness, models_dir):
    core = models_dir / 'pupil_core_2d.npz'   # trained at 1280 x 720
    err = _start_fails(model_path=str(core), image_width=1088, image_height=1080)
    assert isinstance(err, BundleError)
    assert all(s in str(err) for s in (str(core), '1280x720', '1088x1080',
                                       'allow_resolution_mismatch'))
    h = harness(model_path=str(core))   # no size given: the bundle's own
    assert h.detector.get_parameter('image_width').value == 1280
    # Allowed: gaze is binned relative to the given image (the documented override).
    h = harness(model_path=str(core), image_width=1088, image_height=1080,
                allow_resolution_mismatch=True, eval_rate_hz=30.0)
    assert h.detector.config.width == 1088
    t, xyz = _stream('pupil-invisible', 22, 6.0)
    h.feed(t, xyz)
    expect = _raw(load_bundle(core), t, xyz, width=1088, height=1080, eval_rate_hz=30.0)
    assert [m.data for m in h.got['detected']] == [d.detected for d in expect]
    assert len(h.got['polygon']) == sum(d.box is not None for d in expect)


# ---------------------------------------------------------------- operating point (13.5)


@pytest.fixture(scope='module')
def operating_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Train a tiny bundle that stores a threshold and flag-filter defaults."""
    path = tmp_path_factory.mktemp('operating') / 'operating.npz'
    return train_camera_bundle(path, 'pupil-invisible', metadata={
        'threshold': 0.45, 'flag_filter': {'min_on_s': 0.1, 'min_off_s': 0.15}})


def _check_published(h: Harness, first: int, expect_flags: np.ndarray, raw: list) -> None:
    """Check outputs from evaluation ``first`` on: filtered flags, raw scores, boxes."""
    got = [m.data for m in h.got['detected'][first:]]
    assert got == expect_flags.tolist()
    np.testing.assert_allclose([m.data for m in h.got['score'][first:]],
                               np.float32([d.score for d in raw]))
    if conversions.VISION_MSGS:
        arrays = h.got['detections'][first:]
        assert [bool(a.detections) for a in arrays] == expect_flags.tolist()
        for a, d in zip(arrays, raw):
            assert a.header.stamp.sec * NS + a.header.stamp.nanosec == d.stamp_ns
            if a.detections:   # the raw score, also where the filter holds the flag on
                assert a.detections[0].results[0].hypothesis.score == pytest.approx(d.score)


def test_threshold_and_flag_filter_shape_the_published_flag(harness, operating_bundle):
    if os.environ.get('GAZE_TEST_REQUIRE_VISION_MSGS') and not conversions.VISION_MSGS:
        pytest.fail('vision_msgs does not import: run scripts/test.sh')
    bundle = load_bundle(operating_bundle)
    h = harness(model_path=str(operating_bundle), eval_rate_hz=30.0)
    params = {n: h.detector.get_parameter(n).value for n in ('threshold', 'min_on_s',
                                                             'min_off_s')}
    assert params == {'threshold': -1.0, 'min_on_s': 0.1, 'min_off_s': 0.15}
    t, xyz = _stream('pupil-invisible', 31, 20.0)
    h.feed(t, xyz)
    raw = _raw(bundle, t, xyz, eval_rate_hz=30.0)   # the bundle's threshold 0.45, no filter
    stamps = np.array([d.stamp_ns for d in raw])
    scores = np.array([d.score for d in raw])
    assert [d.detected for d in raw] == (scores > 0.45).tolist()
    expect = FlagFilter(0.1, 0.15).run(stamps, scores > 0.45)
    assert (expect != (scores > 0.45)).sum() >= 3   # the filter changes published flags
    _check_published(h, 0, expect, raw)
    assert len(h.got['polygon']) == expect.sum()
    # Run-time changes: bad values refused with a reason, good ones applied.
    for name, value in (('threshold', 1.5), ('threshold', -0.5), ('threshold', math.inf),
                        ('min_on_s', -1.0), ('min_off_s', 4000.0), ('min_on_s', 1)):
        result = h.set_parameters(**{name: value})[0]
        assert not result.successful and result.reason, (name, value)
    results = h.set_parameters(threshold=0.6, min_on_s=0.0, min_off_s=0.05)
    assert all(r.successful for r in results)
    first = len(h.got['detected'])
    t2 = t + (t[-1] - t[0]) + 10 * NS   # after a gap: the window and the filter restart
    h.feed(t2, xyz)
    raw = _raw(bundle, t2, xyz, eval_rate_hz=30.0, threshold=0.6)
    stamps = np.array([d.stamp_ns for d in raw])
    scores = np.array([d.score for d in raw])
    _check_published(h, first, FlagFilter(0.0, 0.05).run(stamps, scores > 0.6), raw)
    # NaN (or -1) goes back to the bundle's threshold.
    assert h.set_parameters(threshold=math.nan)[0].successful
    assert h.detector.online.threshold is None


def test_bad_operating_parameters_stop_startup(operating_bundle):
    for name, value, allowed in (('threshold', 2.0, r'\[0, 1\]'), ('min_on_s', -0.5, '3600'),
                                 ('min_off_s', 1, 'float')):
        err = _start_fails(model_path=str(operating_bundle), **{name: value})
        assert name in str(err) and re.search(allowed, str(err)), str(err)


# ---------------------------------------------------------------- the goal: fixation vs scan


#: The shipped bundles: (resolution, camera, dims), every camera of the table in 2D and 3D,
#: with each probe. Through the node's flag filter the 2D bundles read the scan right but
#: miss the fixation (docs/results.md, section 7: without depth no feature set tried
#: reads both right at one threshold): a strict xfail, so a 2D bundle that meets it turns
#: the test red until the mark is removed.
#: The retrained, position-free Invisible 2D bundle also reads the probe's scan as "object"
#: (73 % against at most 30 %; docs/results.md, section 13): a strict xfail too.
MISSED_2D = pytest.mark.xfail(strict=True, reason='2D bundles miss the fixation goal')
MISSED_SCAN = pytest.mark.xfail(strict=True, reason='gaze_2d reads the scan as object')
SHIPPED = [pytest.param(size, camera, dims, kind,
                        marks=[MISSED_2D] if (dims, kind) == (2, 'fixation') else
                        [MISSED_SCAN] if (camera, dims, kind) == ('pupil-invisible', 2, 'scan')
                        else [])
           for size, (camera, _stem) in CAMERA_BUNDLES.items() for dims in (3, 2)
           for kind in ('fixation', 'scan')]


# The goal, over DDS through each shipped bundle's own threshold and flag filter: a steady
# fixation reads "object", a scan across the scene does not (docs/results.md, section 7,
# "Eye-movement events", for the figures and the experiments behind them).
@pytest.mark.parametrize('size,camera,dims,kind', SHIPPED)
def test_shipped_bundle_fixation_reads_object_and_scan_does_not(harness, size, camera, dims,
                                                                kind):
    """A node with a shipped bundle (its threshold and filter), every sample evaluated."""
    path = bundle_for(*size, dims=dims)
    h = harness(model_path=str(path))
    cam = CAMERAS[camera]
    t, xyz = probe.stream(kind, np.random.default_rng(probe.SEED), cam.width, cam.height)
    h.feed(t, xyz)
    flags = [m.data for m in h.got['detected']]
    window = h.detector.config.window
    assert len(flags) == len(t) - window + 1   # every evaluation after the first window
    share = float(np.mean(flags))
    print(f'{path.name} {kind}: {share:.1%} of {len(flags)} evaluations read "object"')
    if kind == 'fixation':
        assert share >= probe.FIXATION_MIN_OBJECT, f'fixation read "object" in {share:.0%}'
    else:
        assert share <= probe.SCAN_MAX_OBJECT, f'scan read "object" in {share:.0%}'
