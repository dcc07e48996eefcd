"""``adapt``: the bundle's recipe refitted on its re-simulated prior plus the user's labels.

Real files throughout: simulated datasets written in the native layout, bundles trained by
``train`` and saved, the CLI end to end; the bad-input cases leave nothing written.
"""

import dataclasses
import json

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle, save_bundle
from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.metrics import binary_metrics
from gaze_object_detector.data.recording import read_dataset
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning import adapt
from gaze_object_detector.learning.prior import simulate_entry
from gaze_object_detector.learning.training import dataset_windows, fit_bundle
import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

TRAIN = ['--classifier', 'events_moments', '--regressor', 'moments', '--preset', 'tuned',
         '--window', '100', '--grid', '8', '--dims', '3', '--stride', '2']


@pytest.fixture(scope='module')
def data(tmp_path_factory):
    """Simulate a two-recording walking prior, train its bundle, simulate user recordings."""
    tmp = tmp_path_factory.mktemp('adapt')
    simulate_dataset(tmp / 'walk', recordings=2, minutes=0.5, seed=3, progress=False)
    simulate_dataset(tmp / 'user1', recordings=1, minutes=1.0, seed=41, progress=False,
                     scenario='tabletop', protocol=False)
    simulate_dataset(tmp / 'user2', recordings=2, minutes=0.5, seed=42, progress=False,
                     scenario='tabletop', protocol=False)
    simulate_dataset(tmp / 'neon', recordings=1, minutes=0.3, seed=5, progress=False,
                     camera='neon', protocol=False)
    assert main(['train', str(tmp / 'walk'), *TRAIN, '--out', str(tmp / 'walk.npz')]) == 0
    return tmp


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


def test_train_stores_what_re_simulates_its_prior(data):
    prior = load_bundle(data / 'walk.npz').metadata['prior']
    recs = read_dataset(data / 'walk')
    assert [e['id'] for e in prior['recordings']] == [r.recording_id for r in recs]
    for entry, rec in zip(prior['recordings'], recs):
        again = simulate_entry(entry)
        np.testing.assert_array_equal(again.gaze_t, rec.gaze_t)
        np.testing.assert_allclose(again.gaze_xyz, rec.gaze_xyz, atol=1e-6, equal_nan=True)
        np.testing.assert_array_equal(again.box_t, rec.box_t)


def test_prior_re_simulated_equals_the_training_datasets_and_the_cache(data, tmp_path):
    bundle = load_bundle(data / 'walk.npz')
    recipe = adapt.Recipe.of(bundle.metadata, 'walk.npz')
    assert (recipe.classifier, recipe.regressor, recipe.preset, recipe.label,
            recipe.stride) == ('events_moments', 'moments', 'tuned', 'frame', 2)
    sim = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w',
                              cache=tmp_path / 'cache')
    read = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w',
                               datasets=[data / 'walk'])
    cached = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w',
                                 cache=tmp_path / 'cache')   # read back from the cache
    assert len(list((tmp_path / 'cache').iterdir())) == 1
    assert bundle.metadata['training']['windows'] == len(sim) == len(read) == len(cached)
    for other in (read, cached):
        np.testing.assert_array_equal(other.frame_label, sim.frame_label)
        np.testing.assert_array_equal(other.X.indices, sim.X.indices)
        np.testing.assert_allclose(other.X.data, sim.X.data, atol=1e-6)


def test_folds_by_recording_and_blocked_in_time(data):
    config = load_bundle(data / 'walk.npz').config
    two = dataset_windows(read_dataset(data / 'user2'), config)
    folds, scheme = adapt.user_folds(two, 5)
    assert scheme == '2 folds by recording' and len(folds) == 2
    for train, test in folds:
        assert not set(two.recording[train]) & set(two.recording[test])
    with pytest.raises(ModelError, match='folds'):   # issue #29 D9: not scikit-learn's
        adapt.user_folds(two, 1)
    one = dataset_windows(read_dataset(data / 'user1'), config)
    folds, scheme = adapt.user_folds(one, 4)
    assert 'blocked in time' in scheme and len(folds) == 4
    assert sorted(np.concatenate([te for _, te in folds]).tolist()) == list(range(len(one)))
    for train, test in folds:
        lo, hi = one.t_first[test].min(), one.t_end[test].max()
        assert len(train) > 0
        # No training window shares a moment with the test block.
        assert ((one.t_end[train] < lo) | (one.t_first[train] > hi)).all()
        assert len(train) < len(one) - len(test)   # the overlapping neighbours were purged


def test_adapt_end_to_end_one_recording(data, tmp_path, capsys):
    out = tmp_path / 'mine.npz'
    assert main(['adapt', str(data / 'walk.npz'), str(data / 'user1'), '--out', str(out),
                 '--weight', '4', '--folds', '3', '--no-progress']) == 0
    text = capsys.readouterr().out
    new, old = load_bundle(out), load_bundle(data / 'walk.npz')
    report = new.metadata['adapt']
    assert report['scheme'] == '3 folds blocked in time (one recording)'
    assert report['weight'] == 4 and report['user_recordings'] == ['user.rec00']
    # The recipe is the bundle's: methods, preset, label, feature config.
    for role in ('classifier', 'regressor'):
        assert new.metadata[role]['method'] == old.metadata[role]['method']
        assert new.metadata[role]['preset'] == old.metadata[role]['preset']
    assert new.config == old.config and new.metadata['classifier']['label'] == 'frame'
    assert new.metadata['prior'] == old.metadata['prior']
    user = dataset_windows(read_dataset(data / 'user1'), old.config)   # stride 1: every frame
    assert report['user_windows'] == len(user)
    # Weights are sample weights: each window once in the training set.
    assert new.metadata['training']['windows'] == report['prior_windows'] + len(user)
    # The unadapted figures are the old bundle's on the same windows, recomputed here.
    score, detected, _ = old.predict(user.X)
    assert report['unadapted']['roc_auc'] == pytest.approx(
        roc_auc_score(user.frame_label, score), abs=1e-9)
    assert report['unadapted'] == pytest.approx(
        binary_metrics(user.frame_label, detected, score), nan_ok=True)
    assert 'unadapted bundle' in text and 'adapted (held-out folds)' in text
    for name in ('unadapted', 'adapted'):
        assert f'{report[name]["roc_auc"]:6.3f} {report[name]["balanced_accuracy"]:9.3f}' in text
    if report['threshold_chosen']:
        assert new.metadata['threshold'] == pytest.approx(new.threshold)
        assert new.metadata['chosen_on']['windows'] == len(user)
    assert f'adapt: wrote {out}' in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ['mine.npz', 'mine.npz.sha256']


def test_adapt_by_recording_with_a_prior_cache_is_repeatable(data, tmp_path):
    args = ['adapt', str(data / 'walk.npz'), str(data / 'user2'), '--folds', '2',
            '--prior-cache', str(tmp_path / 'cache'), '--no-progress']
    assert main([*args, '--out', str(tmp_path / 'a.npz')]) == 0
    assert main([*args, '--out', str(tmp_path / 'b.npz')]) == 0   # from the cache
    a, b = load_bundle(tmp_path / 'a.npz'), load_bundle(tmp_path / 'b.npz')
    assert a.metadata['adapt']['scheme'] == '2 folds by recording'
    user = dataset_windows(read_dataset(data / 'user2'), a.config)
    np.testing.assert_allclose(a.predict(user.X)[0], b.predict(user.X)[0], atol=1e-9)


def test_too_little_data_keeps_the_bundles_operating_point_and_says_so(data, tmp_path,
                                                                       capsys):
    simulate_dataset(tmp_path / 'short', recordings=1, minutes=0.15, seed=8, progress=False,
                     scenario='tabletop', protocol=False)
    out = tmp_path / 'short.npz'
    assert main(['adapt', str(data / 'walk.npz'), str(tmp_path / 'short'), '--out', str(out),
                 '--folds', '2', '--no-progress']) == 0
    text = capsys.readouterr().out
    assert 'too little data to choose a threshold' in text
    new, old = load_bundle(out), load_bundle(data / 'walk.npz')
    assert not new.metadata['adapt']['threshold_chosen']
    assert new.threshold == old.threshold and new.flag_filter == old.flag_filter


def _bad(argv, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ')
    return err[0]


def test_bad_input_gives_one_error_line_and_writes_nothing(data, tmp_path, capsys):
    walk, user = str(data / 'walk.npz'), str(data / 'user1')
    out = tmp_path / 'out' / 'new.npz'
    (tmp_path / 'out').mkdir()
    # A bundle trained before adapt existed (no prior stored).
    old = fit_bundle(read_dataset(data / 'walk'), FeatureConfig(dims=3, grid=8, window=100),
                     'moments', 'moments', 'tuned')
    save_bundle(old, tmp_path / 'old.npz')
    assert 'stores no prior recipe' in _bad(
        ['adapt', str(tmp_path / 'old.npz'), user, '--out', str(out)], capsys)
    line = _bad(['adapt', walk, str(data / 'neon'), '--out', str(out)], capsys)
    assert 'resolution' in line and walk in line and str(data / 'neon') in line
    assert 'train' not in line   # adapt's own advice (issue #29 D14)
    assert 'missing' in _bad(['adapt', walk, str(tmp_path / 'missing'), '--out', str(out)],
                             capsys)
    assert '.npz' in _bad(['adapt', walk, user, '--out', str(tmp_path / 'out' / 'x.txt')],
                          capsys)
    missing = str(tmp_path / 'nothing.npz')
    assert 'nothing.npz' in _bad(['adapt', missing, user, '--out', str(out)], capsys)
    meta = json.loads(json.dumps(load_bundle(data / 'walk.npz').metadata))
    meta['prior']['simulator_version'] = -1
    config = FeatureConfig(dims=3, grid=8, window=100)
    save_bundle(fit_bundle(read_dataset(data / 'walk'), config,
                           metadata={'prior': meta['prior']}), tmp_path / 'future.npz')
    assert 'simulator version' in _bad(
        ['adapt', str(tmp_path / 'future.npz'), user, '--out', str(out)], capsys)
    assert _listing(tmp_path / 'out') == []
    out.write_bytes(b'mine')
    assert 'exists' in _bad(['adapt', walk, user, '--out', str(out)], capsys)
    assert out.read_bytes() == b'mine'
    for bad in (['--weight', '0'], ['--weight', '1000001'], ['--folds', '1']):
        with pytest.raises(SystemExit):
            main(['adapt', walk, user, '--out', str(out), *bad])


def test_shipped_bundles_prior_is_the_documented_one():
    """The shipped bundle's prior (stored by ``train``) is models/README.md's recipe.

    A bundle made by those commands before ``prior`` existed gets the same recipe re-derived
    from its recording names (``documented_prior``), with the stored window counts to check.
    """
    from gaze_object_detector.data.simulate.dataset import recording_seed
    from gaze_object_detector.learning.prior import check_prior, documented_prior
    from gaze_object_detector.resources import default_bundle_path

    meta = load_bundle(default_bundle_path(3)).metadata
    prior = check_prior(meta, 'gaze_3d.npz')
    derived = documented_prior({k: v for k, v in meta.items() if k != 'prior'})
    assert derived is not None and derived['expect'] == {
        'windows': meta['training']['windows'], 'positive': meta['training']['positive']}
    keys = ('id', 'subject', 'seed', 'population_seed', 'minutes', 'scenario', 'camera')
    assert [[e[k] for k in keys] for e in prior['recordings']] == \
        [[e[k] for k in keys] for e in derived['recordings']]
    entries = prior['recordings']
    assert [e['id'] for e in entries] == meta['training']['recordings']
    for e in entries:
        scenario, k = e['id'].split('_')[0], int(e['id'].rsplit('rec', 1)[1])
        seed = {'walk': 0, 'tabletop': 1}[scenario]
        assert (e['scenario'], e['seed'], e['population_seed'], e['subject'], e['minutes']) \
            == (scenario, recording_seed(seed, k), seed, f's{k % 5}', 5.0)


def test_a_documented_prior_that_does_not_reproduce_the_bundle_is_refused(data, tmp_path,
                                                                          capsys):
    bundle = load_bundle(data / 'walk.npz')
    meta = {k: v for k, v in bundle.metadata.items() if k != 'prior'}
    meta['training'] = {**meta['training'], 'recordings': ['walk_pupil-invisible.rec00'],
                        'simulated': True, 'windows': 7, 'positive': 3}
    save_bundle(fit_bundle(read_dataset(data / 'walk'), bundle.config, 'moments', 'moments',
                           'tuned', metadata=meta, label='frame'), tmp_path / 'made.npz')
    out = tmp_path / 'new.npz'
    err = _bad(['adapt', str(tmp_path / 'made.npz'), str(data / 'user1'), '--out', str(out),
                '--no-progress'], capsys)
    assert 'documented one' in err and "not the bundle's 7 (3)" in err
    assert not out.exists()


def _entry(data, tmp_path):
    bundle = load_bundle(data / 'walk.npz')
    recipe = adapt.Recipe.of(bundle.metadata, 'walk.npz')
    cache = tmp_path / 'cache'
    good = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w', cache=cache)
    (path,) = cache.iterdir()
    return bundle, recipe, cache, path, good


def test_damaged_prior_cache_entries_are_recomputed_with_one_line(data, tmp_path):
    """Issue #29 D8: truncated, empty, bit-flipped, misshapen and empty-of-windows entries."""
    from gaze_object_detector.core.labels import LabelledWindows

    bundle, recipe, cache, path, good = _entry(data, tmp_path)
    raw = path.read_bytes()
    flipped = bytearray(raw)
    flipped[len(raw) // 2] ^= 0xFF
    misshapen = tmp_path / 'misshapen.npz'
    np.savez(misshapen, indptr=good.X.indptr, indices=good.X.indices, data=good.X.data,
             shape=np.asarray([good.X.shape[0], good.X.shape[1] + 1]),
             **{n: getattr(good, n)[:3]
                for n in ('label', 'box', 't_first', 't_end', 't_last', 'frame_label')},
             **{n: getattr(good, n)[:3].astype(str)
                for n in ('recording', 'subject', 'scenario')})
    empty_windows = tmp_path / 'none.npz'
    good.take(np.zeros(0, np.int64)).save(empty_windows)
    cases = {'truncated': raw[:len(raw) // 3], 'empty': b'', 'bit-flipped': bytes(flipped),
             'misshapen': misshapen.read_bytes(), '0 windows': empty_windows.read_bytes()}
    for name, content in cases.items():
        path.write_bytes(content)
        lines = []
        win = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w', cache=cache,
                                  note=lines.append)
        assert len(lines) == 1 and 'damaged' in lines[0] and str(path) in lines[0], name
        assert len(win) == len(good) > 0, name
        np.testing.assert_array_equal(win.frame_label, good.frame_label)
        assert len(LabelledWindows.load(path)) == len(good), name   # rewritten whole


def test_a_prior_cache_inside_the_users_dataset_is_refused(data, tmp_path, capsys):
    before = _listing(data / 'user1')
    err = _bad(['adapt', str(data / 'walk.npz'), str(data / 'user1'), '--out',
                str(tmp_path / 'a.npz'), '--prior-cache', str(data / 'user1' / 'cache'),
                '--no-progress'], capsys)
    assert 'inside the dataset' in err and _listing(data / 'user1') == before
    assert not (tmp_path / 'a.npz').exists()


def test_weights_are_sample_weights_and_repeats_are_bounded(data):
    """Issue #29 D3: a huge weight copies no rows; a method without weights is refused."""
    from gaze_object_detector.learning import weighting
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.neighbors import KNeighborsClassifier

    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(200, 3)), rng.integers(0, 2, 200)
    w = np.r_[np.ones(100), np.full(100, 1e6)]
    forest = weighting.fit_weighted(RandomForestClassifier(n_estimators=3, random_state=0),
                                    X, y, w)
    assert forest.n_features_in_ == 3
    with pytest.raises(ModelError, match='sample weights'):
        weighting.fit_weighted(KNeighborsClassifier(), X, y, w)
    knn = weighting.fit_weighted(KNeighborsClassifier(1), X, y, np.r_[np.ones(100),
                                                                      np.full(100, 2)])
    assert knn.n_samples_fit_ == 300   # small weights: rows repeated


def test_dims_auto_takes_the_2d_sibling_on_flat_depth(data):
    from gaze_object_detector.resources import bundle_for

    bundle = load_bundle(data / 'walk.npz')
    recs = read_dataset(data / 'user1')
    path, same, why = adapt.choose_dims(data / 'walk.npz', bundle, recs, 'auto')
    assert same is bundle and why == ''            # simulated depth varies
    flat = [dataclasses.replace(r, gaze_xyz=np.c_[r.gaze_xyz[:, :2],
                                                  np.full(len(r.gaze_xyz), 0.6)])
            for r in recs]
    for dims, kind in (('auto', 'constant'), ('2', None)):
        path, other, why = adapt.choose_dims(data / 'walk.npz', bundle, flat, dims)
        assert path == bundle_for(bundle.config.width, bundle.config.height, dims=2)
        assert other.config.dims == 2 and '2D bundle' in why
        assert kind is None or kind in why
    path, kept, why = adapt.choose_dims(data / 'walk.npz', bundle, flat, '3')
    assert kept is bundle and 'constant' in why
    nan = [dataclasses.replace(r, gaze_xyz=np.c_[r.gaze_xyz[:, :2],
                                                 np.full(len(r.gaze_xyz), np.nan)])
           for r in recs]
    assert 'none' in adapt.choose_dims(data / 'walk.npz', bundle, nan, 'auto')[2]


@pytest.fixture(scope='module')
def recipes(data):
    """Train the walking prior as the shipped bundles are (make_models.py's options).

    3D with training depth models, 2D position-free.
    """
    out = {}
    for dims, extra in (('3', ['--depth-model', 'vergence,constant', '--position-free']),
                        ('2', ['--position-free'])):
        out[dims] = data / f'walk_{dims}d.npz'
        argv = [a if a != '3' else dims for a in TRAIN]   # TRAIN's one '3' is --dims'
        assert main(['train', str(data / 'walk'), *argv, *extra, '--out', str(out[dims])]) == 0
    return out


def test_the_prior_is_the_bundles_training_data_under_its_whole_recipe(data, recipes,
                                                                       tmp_path):
    """Depth models redraw the prior as train did; the refit reproduces the classifier."""
    bundle = load_bundle(recipes['3'])
    recipe = adapt.Recipe.of(bundle.metadata, 'walk_3d.npz')
    assert recipe.depth_models == ('vergence', 'constant')
    assert {'mean_x', 'mean_y'} <= set(recipe.params[0]['exclude'])
    training = bundle.metadata['training']
    for win in (adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w'),
                adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w',
                                    datasets=[data / 'walk'])):
        counts = (len(win), int(win.target('frame').sum()))
        assert counts == (training['windows'], training['positive'])
    # adapt's final fit with no user window is train's fit: the same forest (deterministic).
    none = win.take(np.zeros(0, int))
    again = adapt._final_fit(bundle.config, recipe, win, none, win, 1, {}, None)
    np.testing.assert_allclose(again.predict(win.X)[0], bundle.predict(win.X)[0], atol=1e-12)
    assert again.metadata['training']['windows'] == training['windows']


def test_the_prior_cache_key_holds_the_depth_models_and_method_params(data, recipes,
                                                                      tmp_path):
    counts = []
    for path in (data / 'walk.npz', recipes['3']):   # the same prior and feature config
        bundle = load_bundle(path)
        win = adapt.prior_windows(bundle.metadata, bundle.config,
                                  adapt.Recipe.of(bundle.metadata, 'b'), 'b',
                                  cache=tmp_path / 'cache')
        counts.append((len(win), bundle.metadata['training']['windows']))
    assert len(list((tmp_path / 'cache').iterdir())) == 2
    # Each its own bundle's windows (one copy per depth model), not the other's entry.
    assert counts[0][0] == counts[0][1] != counts[1][0] == counts[1][1]


def test_a_position_free_bundle_is_adapted_position_free(data, recipes):
    """The 2D sibling ``--dims auto`` picks is refitted with its own method parameters."""
    from gaze_object_detector.core.predict import moment_names
    from gaze_object_detector.core.events import event_names

    bundle = load_bundle(recipes['2'])
    recipe = adapt.Recipe.of(bundle.metadata, 'walk_2d.npz')
    prior = adapt.prior_windows(bundle.metadata, bundle.config, recipe, 'w')
    user = adapt.user_windows(read_dataset(data / 'user1'), bundle.config, recipe,
                              [data / 'user1'], 'out.npz')
    new, _ = adapt.adapt_windows(bundle, prior, user, 4, 2)
    assert new.metadata['method_params'] == bundle.metadata['method_params']
    names = moment_names(2, 'moments') + event_names(2)
    kept = [names[i] for i in new.estimators[0].steps[0][1].columns]
    assert kept and not {'mean_x', 'mean_y'} & set(kept)
