"""``learning-curve``: the one command behind docs/learning_curve.md, on a tiny input."""

import json

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning import curve
import numpy as np
import pytest

TRAIN = ['--classifier', 'events_moments', '--regressor', 'moments', '--preset', 'tuned',
         '--window', '100', '--grid', '6', '--dims', '3', '--stride', '3']
TINY = ['--source-recordings', '3', '--source-minutes', '0.4', '--test-recordings', '1',
        '--test-minutes', '0.5', '--repeats', '1', '--folds', '2', '--no-progress']


@pytest.fixture(scope='module')
def bundle(tmp_path_factory):
    """Train a small bundle whose recipe the curve measures."""
    tmp = tmp_path_factory.mktemp('curve')
    simulate_dataset(tmp / 'walk', recordings=2, minutes=0.4, seed=2, progress=False)
    assert main(['train', str(tmp / 'walk'), *TRAIN, '--out', str(tmp / 'b.npz')]) == 0
    return tmp / 'b.npz'


def test_source_entries_are_what_simulate_writes(tmp_path):
    from gaze_object_detector.data.recording import read_dataset
    from gaze_object_detector.learning.prior import prior_recipe

    sizes = curve.CurveSizes(source_recordings=2, source_minutes=0.2)
    for depth in ({}, {'depth_model': 'vergence'}):   # the default, clean, and another
        d = tmp_path / f'd{len(depth)}'
        simulate_dataset(d, recordings=2, minutes=0.2, subjects=5, seed=4, progress=False,
                         scenario='tabletop', camera='neon', **depth)
        stored = prior_recipe(read_dataset(d))['recordings']
        assert curve.source_entries('tabletop', 'neon', sizes, seed=4, **depth) == stored


def test_the_source_bundle_is_what_train_makes_of_the_same_simulation(tmp_path):
    """Depth models and method parameters included: the bundle's whole recipe."""
    from gaze_object_detector.learning.adapt import Recipe

    simulate_dataset(tmp_path / 'walk', recordings=2, minutes=0.3, seed=2, progress=False)
    extra = ['--depth-model', 'vergence,constant', '--position-free']
    assert main(['train', str(tmp_path / 'walk'), *TRAIN, *extra,
                 '--out', str(tmp_path / 'b.npz')]) == 0
    b = load_bundle(tmp_path / 'b.npz')
    one, prior = curve.source_bundle(b, 'tabletop', curve.CurveSizes(2, 0.3))
    assert curve.depth_of(b) == ('clean', 'vergence')
    simulate_dataset(tmp_path / 'tab', recordings=2, minutes=0.3, seed=0, progress=False,
                     scenario='tabletop')   # what source_entries says the source is
    assert main(['train', str(tmp_path / 'tab'), *TRAIN, *extra,
                 '--out', str(tmp_path / 'tab.npz')]) == 0
    train = load_bundle(tmp_path / 'tab.npz')
    assert len(prior) == train.metadata['training']['windows']
    assert Recipe.of(one.metadata, 'one') == Recipe.of(train.metadata, 'tab')
    np.testing.assert_allclose(one.predict(prior.X)[0], train.predict(prior.X)[0], atol=1e-12)


def test_learning_curve_command_prints_the_table_and_writes_the_figure(bundle, tmp_path,
                                                                       capsys):
    png, rows_file = tmp_path / 'lc.png', tmp_path / 'lc.json'
    assert main(['learning-curve', str(bundle), '--minutes', '0', '0.5', '--weights', '1',
                 '5', *TINY, '--out', str(png), '--json', str(rows_file)]) == 0
    text = capsys.readouterr().out
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    rows = json.loads(rows_file.read_text())
    assert [(r['minutes'], r['weight']) for r in rows] == [(0.0, 0), (0.5, 1), (0.5, 5)]
    for row in rows:
        assert 0.0 <= row['roc_auc'] <= 1.0 and 0.5 <= row['majority'] <= 1.0
        line = (f'| {row["minutes"]:g} | {row["weight"] if row["minutes"] else "-"} | 1 | '
                f'{row["roc_auc"]:.3f} ({row["roc_auc"]:.3f} - {row["roc_auc"]:.3f}) | '
                f'{row["balanced_accuracy"]:.3f} |')
        assert line in text, line
    # One test set: the majority baseline is the same for every row.
    assert len({round(r['majority'], 9) for r in rows}) == 1
    assert 'walk' in text and 'tabletop' in text and f'wrote {png}' in text


def test_the_recipe_is_the_bundles(bundle):
    b = load_bundle(bundle)
    one, prior = curve.source_bundle(b, 'tabletop', curve.CurveSizes(2, 0.3))
    assert one.config == b.config
    for role in ('classifier', 'regressor'):
        assert one.metadata[role]['method'] == b.metadata[role]['method']
        assert one.metadata[role]['preset'] == b.metadata[role]['preset']
    assert one.metadata['classifier']['label'] == b.metadata['classifier']['label']
    assert set(prior.scenario.tolist()) == {'tabletop'} and one.threshold is not None


def test_same_scenario_is_refused(bundle, tmp_path, capsys):
    assert main(['learning-curve', str(bundle), '--source', 'walk', '--target', 'walk',
                 *TINY, '--out', str(tmp_path / 'x.png')]) == 1
    assert 'both' in capsys.readouterr().err and not (tmp_path / 'x.png').exists()


def test_weights_and_folds_are_bounded_by_their_rules(bundle, tmp_path, capsys):
    """Issue #29 D3 and D9: a weight past the rule, and one fold, stop at the parser."""
    for bad in (['--weights', '1000001'], ['--weights', 'often'], ['--folds', '1']):
        with pytest.raises(SystemExit):
            main(['learning-curve', str(bundle), *TINY, *bad, '--out', str(tmp_path / 'x.png')])
        assert 'error:' in capsys.readouterr().err
    assert not (tmp_path / 'x.png').exists()
