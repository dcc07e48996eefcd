"""Tests of ``resources``: the shipped files and the camera -> bundle table.

The camera bundles other than Pupil Invisible's are trained by the release, not kept in the
tree for tests: the choice is tested against a temporary models folder holding tiny bundles
trained here at each camera's resolution.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.errors import BundleError, FeatureConfigError
from gaze_object_detector.core.heatmap import FeatureConfig, featurize_arrays
from gaze_object_detector.data.recording import read_dataset
from gaze_object_detector.data.simulate.camera import CAMERAS
from gaze_object_detector.data.simulate.dataset import simulate_dataset, simulate_recordings
from gaze_object_detector.learning.training import fit_bundle, predict_csv
from gaze_object_detector.resources import (bundle_for, CAMERA_BUNDLES, CAMERA_DIMS,
                                            default_bundle_path, DEFAULT_RESOLUTION)
import numpy as np
import pytest

CONFIG = FeatureConfig(dims=2, grid=4, window=40)


def train_camera_bundle(path: Path, camera: str, dims: int = 2,
                        metadata: dict | None = None) -> Path:
    """Train a tiny bundle on recordings simulated with ``camera`` (about a second)."""
    recs = simulate_recordings(n=2, minutes=0.25, subjects=1, seed=3, camera=camera)
    width, height = recs[0].width, recs[0].height
    config = dataclasses.replace(CONFIG, dims=dims, width=width, height=height)
    return save_bundle(fit_bundle(recs, config, metadata=metadata), path)


@pytest.fixture(scope='module')
def models_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp('models')
    for camera, stem in CAMERA_BUNDLES.values():
        train_camera_bundle(folder / f'{stem}_2d.npz', camera)
    return folder


def test_every_camera_gets_the_bundle_trained_at_its_resolution(models_dir):
    assert set(CAMERA_BUNDLES) == {(1088, 1080), (1600, 1200), (1280, 720)}
    for (width, height), (camera, _) in CAMERA_BUNDLES.items():  # the simulator's cameras
        assert (CAMERAS[camera].width, CAMERAS[camera].height) == (width, height)
    for (width, height), (camera, stem) in CAMERA_BUNDLES.items():
        path = bundle_for(width, height, dims=2, models_dir=models_dir)
        assert path == models_dir / f'{stem}_2d.npz', camera
        cfg = load_bundle(path).config
        assert (cfg.width, cfg.height) == (width, height), camera
    assert bundle_for(1600, 1200, dims=3, models_dir=models_dir).name == 'neon_3d.npz'
    assert bundle_for(1280, 720, models_dir=str(models_dir)).name == 'pupil_core_3d.npz'


def test_default_bundle_is_the_default_cameras():
    assert DEFAULT_RESOLUTION == (1088, 1080)
    for dims in (2, 3):
        path = default_bundle_path(dims)
        assert path == bundle_for(*DEFAULT_RESOLUTION, dims=dims)
        assert path.name == f'gaze_{dims}d.npz' and path.is_file()
        cfg = load_bundle(path).config
        assert (cfg.width, cfg.height, cfg.dims) == (*DEFAULT_RESOLUTION, dims)
    # dims 0 (the default): what the camera's tracker gives; Pupil Invisible has no depth
    assert default_bundle_path(models_dir='/x') == Path('/x/gaze_2d.npz')
    assert [bundle_for(w, h, models_dir='/x').name for (w, h) in CAMERA_DIMS] == [
        'gaze_2d.npz', 'neon_3d.npz', 'pupil_core_3d.npz']
    assert set(CAMERA_DIMS) == set(CAMERA_BUNDLES)


def test_unknown_resolution_or_dims_is_one_clear_error():
    with pytest.raises(BundleError) as err:
        bundle_for(1920, 1080)
    text = str(err.value)
    assert '1920x1080' in text
    for (width, height), (camera, _) in CAMERA_BUNDLES.items():
        assert f'{width}x{height} ({camera})' in text
    assert 'model_path' in text
    for dims in (1, 4, True):
        with pytest.raises(BundleError, match=f'dims={dims!r}'):
            bundle_for(1088, 1080, dims=dims)
        with pytest.raises(BundleError, match='use 2, 3 or 0'):
            default_bundle_path(dims)


# ---------------------------------------------------------------- predict with another camera


def test_predict_refuses_another_resolution_unless_allowed(models_dir, tmp_path, capsys):
    """A Pupil Core dataset and the Pupil Invisible bundle: refused; allowed: warned once."""
    data = tmp_path / 'core'
    simulate_dataset(data, recordings=2, minutes=0.2, subjects=1, seed=8, progress=False,
                     camera='pupil-core')
    bundle = models_dir / 'gaze_2d.npz'   # trained at 1088 x 1080
    out = tmp_path / 'p.csv'
    assert main(['predict', str(bundle), str(data), '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('error:')
    assert all(s in err for s in ('1280x720', '1088x1080', '--allow-resolution-mismatch'))
    assert not out.exists()
    assert main(['predict', str(bundle), str(data), '--out', str(out),
                 '--allow-resolution-mismatch']) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if line.startswith('warning:')]
    assert len(warnings) == 1 and '2 recording(s)' in warnings[0] and '1280x720' in warnings[0]
    # Binned relative to the recording's own size: the model's answers on those windows.
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    model = load_bundle(bundle)
    own = dataclasses.replace(model.config, width=1280, height=720)
    for rec in read_dataset(data):
        mine = [r for r in rows if r['recording'] == rec.recording_id]
        t_end = np.array([int(r['t_end']) for r in mine], np.int64)
        X = featurize_arrays(rec.gaze_t, rec.gaze_xyz, t_end, own)[0]
        np.testing.assert_allclose([float(r['score']) for r in mine], model.predict(X)[0],
                                   atol=1e-6)
    with pytest.raises(FeatureConfigError, match='1280x720'):   # the library call too
        predict_csv(bundle, data, tmp_path / 'q.csv')


def test_every_shipped_bundle_names_the_command_that_makes_it_again(capsys):
    paths = sorted(default_bundle_path(3).parent.glob('*.npz'))
    assert len(paths) == 6
    for path in paths:
        meta = load_bundle(path).metadata
        assert meta['training']['simulated'] is True
        made_by = meta['made_by']
        assert made_by.startswith(f'python scripts/make_models.py --only {path.stem} '
                                  '(simulated '), made_by
        assert main(['bundle', str(path)]) == 0
        assert f'made by: {made_by}' in capsys.readouterr().out
