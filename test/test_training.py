"""What a bundle stores of train's depth options (model, summary, position-free, depth stats)."""

from __future__ import annotations

from pathlib import Path

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.recording import read_dataset
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning.training import redraw_depth
import numpy as np
import pytest


@pytest.fixture(scope='module')
def dataset(tmp_path_factory) -> Path:
    """Four simulated 20 s recordings of two subjects (Neon: depth), on disk."""
    out = tmp_path_factory.mktemp('ds') / 'sim'
    simulate_dataset(out, recordings=4, minutes=1 / 3, subjects=2, seed=5, camera='neon',
                     progress=False)
    return out


def test_redraw_depth_one_copy_per_model_from_its_own_stream(dataset) -> None:
    recs = read_dataset(dataset)
    out = redraw_depth(recs, ['vergence', 'constant'], 3)
    assert [r.recording_id for r in out] == [r.recording_id for r in recs] * 2
    for k, rec in enumerate(recs):
        verg, const = out[k], out[len(recs) + k]
        np.testing.assert_array_equal(verg.gaze_xyz[:, :2], rec.gaze_xyz[:, :2])
        np.testing.assert_array_equal(verg.gaze_t, rec.gaze_t)
        z, zv, zc = rec.gaze_xyz[:, 2], verg.gaze_xyz[:, 2], const.gaze_xyz[:, 2]
        assert np.isnan(zv[np.isnan(z)]).all()          # NaN stays NaN
        ok = np.isfinite(zc)
        # constant: one distance per recording (a small jitter), whatever the recorded one
        assert np.std(np.log(zc[ok])) < 0.2 < np.std(np.log(z[np.isfinite(z)]))
        assert not np.allclose(zv[np.isfinite(zv)], z[np.isfinite(zv)], rtol=0.01)
    again = redraw_depth(recs, ['vergence', 'constant'], 3)
    other = redraw_depth(recs, ['vergence', 'constant'], 4)
    assert all(np.array_equal(a.gaze_xyz, b.gaze_xyz, equal_nan=True)
               for a, b in zip(out, again))
    assert not np.array_equal(out[0].gaze_xyz, other[0].gaze_xyz, equal_nan=True)


def test_train_depth_model_is_used_and_stored(dataset, tmp_path, capsys) -> None:
    common = ['train', str(dataset), '--classifier', 'events_moments', '--regressor',
              'moments', '--preset', 'tuned', '--window', '100', '--grid', '6', '--dims', '3',
              '--force']
    plain, redrawn = tmp_path / 'plain.npz', tmp_path / 'redrawn.npz'
    assert main([*common, '--out', str(plain)]) == 0
    assert main([*common, '--depth-model', 'vergence,constant', '--depth-summary', 'robust',
                 '--position-free', '--out', str(redrawn)]) == 0
    text = capsys.readouterr().out
    assert 'training depth redrawn with: vergence, constant' in text
    b0, b1 = load_bundle(plain), load_bundle(redrawn)
    assert 'depth_models' not in b0.metadata
    assert b1.metadata['depth_models'] == ['vergence', 'constant']
    assert '--depth-model vergence,constant --depth-summary robust --position-free' in \
        b1.metadata['command']
    # twice the recordings' windows (one copy per model), the same recordings named once
    assert b1.metadata['training']['recordings'] == b0.metadata['training']['recordings']
    ratio = b1.metadata['training']['windows'] / b0.metadata['training']['windows']
    assert 1.8 < ratio < 2.05   # vergence drops the windows whose samples lost their depth
    clf = b1.classifier_model
    assert clf['params']['depth_summary'] == 'robust'
    assert b1.regressor_model['params']['depth_summary'] == 'robust'
    # position-free: no split on mean_x / mean_y (columns 0 and 1 of the summary)
    assert not set(np.asarray(clf['arrays']['feature']).tolist()) & {0, 1}
    assert set(np.asarray(b0.classifier_model['arrays']['feature']).tolist()) & {0, 1}
    recs = read_dataset(dataset)
    config = FeatureConfig(dims=3, grid=6, window=100, width=recs[0].width,
                           height=recs[0].height, events=b1.config.events)
    score, _, _ = b1.predict(labelled_windows(recs, config).X)
    assert np.isfinite(score).all()


def test_train_refuses_bad_depth_options(dataset, tmp_path, capsys) -> None:
    base = ['train', str(dataset), '--window', '100', '--grid', '6', '--dims', '3',
            '--out', str(tmp_path / 'b.npz')]
    with pytest.raises(SystemExit):
        main([*base, '--depth-model', 'vergence,fog'])
    assert "unknown depth model 'fog'" in capsys.readouterr().err
    assert main([*base, '--classifier', 'tree', '--position-free']) == 1
    err = capsys.readouterr().err
    assert err.count('error:') == 1 and "the classifier 'tree' has no window summary" in err
    assert not (tmp_path / 'b.npz').exists()


def test_train_depth_stats_robust_is_stored_and_predicts(dataset, tmp_path, capsys) -> None:
    """``--depth-stats robust``: 4 more event columns, stored in the events config."""
    out = tmp_path / 'robust.npz'
    base = ['train', str(dataset), '--classifier', 'events_moments', '--regressor', 'moments',
            '--preset', 'tuned', '--window', '100', '--grid', '6', '--stride', '4']
    assert main([*base, '--dims', '3', '--depth-stats', 'robust', '--out', str(out)]) == 0
    b = load_bundle(out)
    assert b.config.events is not None and b.config.events.depth_stats == 'robust'
    assert b.config.n_events == 24 and '--depth-stats robust' in b.metadata['command']
    recs = read_dataset(dataset)
    score, _, _ = b.predict(labelled_windows(recs, b.config).X)
    assert np.isfinite(score).all()
    capsys.readouterr()
    assert main([*base, '--dims', '2', '--depth-stats', 'robust',
                 '--out', str(tmp_path / 'b2.npz')]) == 1
    err = capsys.readouterr().err
    assert err.count('error:') == 1 and '--depth-stats robust: needs --dims 3' in err
