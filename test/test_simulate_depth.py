"""data/simulate/depth.py: the named depth models, and how the simulator uses them."""

from __future__ import annotations

import math

from gaze_object_detector.core.errors import SimulationError
from gaze_object_detector.data.simulate import depth as D
from gaze_object_detector.data.simulate.camera import CAMERAS
from gaze_object_detector.data.simulate.gaze import lowpass
from gaze_object_detector.data.simulate.simulation import simulate
from gaze_object_detector.learning.prior import prior_recipe, simulate_entry
import numpy as np
import pytest

MODELS = (*D.DEPTH_MODELS, 'lognormal:0.08', 'lognormal:0.5')


def _held(distance_m: float, seconds: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, seconds, 0.005)
    return np.full(len(t), distance_m), t


@pytest.mark.parametrize('name', MODELS)
def test_every_model_keeps_nan_is_pure_and_deterministic(name):
    depth, t = _held(1.2, 5.0)
    depth[[3, 50, 51, 700]] = np.nan
    before = depth.copy()
    a = D.apply_depth_model(name, np.random.default_rng(5), depth, t)
    b = D.apply_depth_model(name, np.random.default_rng(5), depth, t)
    assert np.isnan(a[[3, 50, 51, 700]]).all()
    assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(depth, before, equal_nan=True)
    assert a.shape == depth.shape


def test_bad_names_are_one_error_naming_the_allowed_ones():
    for bad in ('vergance', 'lognormal:', 'lognormal:-1', 'lognormal:nan', 'lognormal:x', 3):
        with pytest.raises(SimulationError, match='clean, vergence, constant, none'):
            D.apply_depth_model(bad, np.random.default_rng(0), *_held(1.0, 0.1))
    with pytest.raises(SimulationError, match='1-D of one length'):
        D.apply_depth_model('clean', np.random.default_rng(0), np.ones(3), np.ones(4))
    assert D.resolve_depth_model('camera', 'neon') == 'vergence'
    assert {D.resolve_depth_model('camera', c) for c in CAMERAS} <= set(D.DEPTH_MODELS)
    assert set(D.CAMERA_DEFAULT_DEPTH) == set(CAMERAS)


def test_none_is_all_nan():
    assert np.isnan(D.apply_depth_model('none', np.random.default_rng(0), *_held(2.0))).all()


def test_clean_is_the_old_formula():
    """The simulator's depth noise before depth models, written out: same draws, same values."""
    depth = np.linspace(0.5, 20.0, 4000)
    t = np.arange(4000) * 0.005
    rng = np.random.default_rng(11)
    old = depth * np.exp(lowpass(rng, 4000, 0.005, 0.5, 0.06) + rng.normal(0, 0.03, 4000))
    new = D.apply_depth_model('clean', np.random.default_rng(11), depth, t)
    assert np.allclose(new, old, rtol=1e-12, atol=0.0)
    spread = np.std(np.log(new / depth))
    assert 0.05 < spread < 0.09                     # about 7 % at every distance


def test_vergence_error_grows_with_distance_as_calibrated():
    """The relative depth error is about sd(angle) / vergence angle (within 25 %).

    sd(angle) is the model's stationary sd, VERGENCE_SD_DEG (calibrated on the real Neon
    recording by experiments/calibrate_vergence.py); the vergence angle that of the wearer's IED.
    Beyond that the angle can cross zero: those samples have no depth (NaN).
    """
    errors = []
    for d in (0.5, 0.8, 1.5):
        z = D.apply_depth_model('vergence', np.random.default_rng(3), *_held(d))
        angle = np.degrees(2 * np.arctan2(D.WEARER_IED_MM / 2000, z))
        true = math.degrees(2 * math.atan2(D.WEARER_IED_MM / 2000, d))
        assert np.nanstd(angle) == pytest.approx(D.VERGENCE_SD_DEG, rel=0.15)
        assert np.nanmedian(angle) == pytest.approx(true, abs=0.1)
        expected = math.radians(D.VERGENCE_SD_DEG) / math.radians(true)
        mad = np.nanmedian(np.abs(np.log(z / d))) / 0.6745      # robust sd of log depth
        assert mad == pytest.approx(expected, rel=0.25), d
        errors.append(mad)
    assert errors[0] < errors[1] < errors[2]
    far = D.apply_depth_model('vergence', np.random.default_rng(3), *_held(5.0))
    assert 0.02 < np.isnan(far).mean() < 0.6        # diverging: no depth, as core/vergence


def test_vergence_noise_is_correlated_and_heavy_tailed():
    noise = D.vergence_noise(np.random.default_rng(4), _held(1.0, 300.0)[1])
    dev = noise - noise.mean()
    lag1 = np.mean(dev[1:] * dev[:-1]) / np.mean(dev * dev)
    assert 0.3 < lag1 < 0.8                          # real: 0.48 at one 5 ms sample
    assert np.mean(dev ** 4) / np.mean(dev ** 2) ** 2 - 3 > 0.2


def test_constant_is_one_distance_per_recording_with_a_small_jitter():
    levels = []
    for seed in range(20):
        depth, t = _held(1.0, 30.0)
        depth = np.linspace(0.3, 40.0, len(t))      # whatever is fixated
        z = D.apply_depth_model('constant', np.random.default_rng(seed), depth, t)
        assert np.std(np.log(z)) < 0.1
        half = len(z) // 2                           # the fixated distance grows 10-fold
        assert abs(math.log(np.median(z[half:]) / np.median(z[:half]))) < 0.15
        levels.append(np.median(z))
    assert 0.45 < np.median(levels) < 0.75           # around the real mapper's 0.58 m


@pytest.mark.parametrize('sd', (0.08, 0.16, 0.3, 0.5))
def test_lognormal_sd_is_the_sd_of_log_depth(sd):
    depth, t = _held(2.0, 300.0)
    z = D.apply_depth_model(f'lognormal:{sd}', np.random.default_rng(9), depth, t)
    assert np.std(np.log(z / depth)) == pytest.approx(sd, rel=0.15)


def test_simulator_x_y_frames_boxes_are_the_same_for_every_depth_model():
    """Only z changes with the model; recording.json and the prior recipe name it."""
    base = simulate('r', 's1', 4, minutes=0.3, camera='neon', depth_model='clean').recording
    for name in MODELS[1:]:
        rec = simulate('r', 's1', 4, minutes=0.3, camera='neon', depth_model=name).recording
        for field in ('gaze_t', 'frame_t', 'box_t', 'boxes'):
            assert np.array_equal(getattr(rec, field), getattr(base, field)), (name, field)
        assert np.array_equal(rec.gaze_xyz[:, :2], base.gaze_xyz[:, :2], equal_nan=True)
        assert rec.meta['depth_model'] == name
        assert not np.allclose(rec.gaze_xyz[:, 2], base.gaze_xyz[:, 2], equal_nan=True)
    camera = simulate('r', 's1', 4, minutes=0.3, camera='neon', depth_model='camera').recording
    assert camera.meta['depth_model'] == 'vergence'
    entry = prior_recipe([camera])['recordings'][0]
    assert entry['depth_model'] == 'vergence'
    again = simulate_entry(entry)
    assert np.array_equal(again.gaze_xyz, camera.gaze_xyz, equal_nan=True)
    old = {k: v for k, v in entry.items() if k != 'depth_model'}     # a bundle made before
    assert np.array_equal(simulate_entry(old).gaze_xyz, base.gaze_xyz, equal_nan=True)
    with pytest.raises(SimulationError, match='unknown depth model'):
        simulate('r', 's1', 4, minutes=0.3, depth_model='sonar')
