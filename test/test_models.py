"""Presets build the documented estimators; the lean predict equals scikit-learn's."""

from __future__ import annotations


from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.core.events import EventConfig
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.core.predict import KINDS, lean_model
from gaze_object_detector.core.predict.moments import moment_names
from gaze_object_detector.core.sparse import Csr
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning import estimators
from gaze_object_detector.learning import methods as models
from gaze_object_detector.learning import registry
from gaze_object_detector.learning.registry import method_module
from gaze_object_detector.learning.sparse import to_scipy
import numpy as np
import pytest
import scipy.sparse as sp
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor
from sklearn.multioutput import MultiOutputRegressor
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC


def _windows(config: FeatureConfig) -> dict:
    """Windows of 4 simulated 40 s recordings: 3 to train, 1 to test."""
    recs = simulate_recordings(4, minutes=40 / 60, subjects=2, seed=7)
    train = labelled_windows(recs[:3], config).take(slice(None, None, 2))  # keeps it fast
    test = labelled_windows(recs[3:], config).take(slice(None, None, 3))
    return {'config': config, 'X': to_scipy(train.X), 'y': train.label, 'box': train.box,
            'Xt': to_scipy(test.X), 'yt': test.label}


@pytest.fixture(scope='module')
def data() -> dict:
    """Heatmap windows (3D grid 8, T=200)."""
    return _windows(FeatureConfig(dims=3, grid=8, window=200))


@pytest.fixture(scope='module')
def data_events() -> dict:
    """Return the same windows with the eye-movement event columns after the cells."""
    return _windows(FeatureConfig(dims=3, grid=8, window=200,
                                  events=EventConfig.for_camera(1088, 1080)))


def _data(method: str, data: dict, data_events: dict) -> dict:
    """Pick the windows: the event methods run on windows with event columns."""
    return data_events if method in registry.EVENT_METHODS else data


def test_paper_presets_mirror_matlab_defaults() -> None:
    knn = models.make_classifier('knn', 'paper', 1000).steps[-1][1]
    assert isinstance(knn, KNeighborsClassifier)
    assert (knn.n_neighbors, knn.metric, knn.weights) == (1, 'euclidean', 'uniform')
    tree = models.make_classifier('tree', 'paper', 1000).steps[-1][1]
    assert isinstance(tree, RandomForestClassifier)
    assert (tree.n_estimators, tree.max_features, tree.bootstrap, tree.min_samples_leaf) == \
        (30, None, True, 1)
    svm = models.make_classifier('svm', 'paper', 400)
    assert isinstance(svm.steps[0][1], StandardScaler) and not svm.steps[0][1].with_mean
    assert isinstance(svm.steps[1][1], SVC)
    assert svm.steps[1][1].gamma == pytest.approx(1 / 400) and svm.steps[1][1].C == 1.0
    reg = models.make_regressor('tree', 'paper', 1000).steps[-1][1]
    assert isinstance(reg, MultiOutputRegressor)
    assert isinstance(reg.estimator, RandomForestRegressor)
    assert (reg.estimator.n_estimators, reg.estimator.min_samples_leaf) == (30, 8)
    gpr = models.make_regressor('gpr', 'paper', 1000).steps[-1][1]
    assert isinstance(gpr, estimators.SubsetGPR) and gpr.active_set_size == 2000


def test_tuned_presets_differ_and_bad_names_fail() -> None:
    knn = models.make_classifier('knn', 'tuned', 1000).steps[-1][1]
    assert knn.n_neighbors == method_module('knn').PARAMS['tuned']['classifier']['n_neighbors']
    assert knn.n_neighbors != 1
    with pytest.raises(ModelError, match='unknown classifier'):
        models.make_classifier('gpr')
    with pytest.raises(ModelError, match='unknown preset'):
        models.make_regressor('tree', 'fancy')


def test_matlab_svr_box_constraint_and_epsilon_rule() -> None:
    rng = np.random.default_rng(0)
    X = rng.random((60, 5))
    y = rng.random(60) * 3
    svr = estimators.MatlabSVR(gamma=0.2).fit(X, y)
    q75, q25 = np.percentile(y, [75, 25])
    assert svr.svr_.C == pytest.approx((q75 - q25) / 1.349)
    assert svr.svr_.epsilon == pytest.approx((q75 - q25) / 13.49)


def test_row_space_embedding_keeps_distances() -> None:
    rng = np.random.default_rng(1)
    A = sp.random(30, 500, density=0.02, random_state=2, format='csr')
    X = sp.random(10, 500, density=0.02, random_state=3, format='csr')
    emb = estimators.RowSpaceEmbedding().fit(A)
    za, zx = emb.transform(A), emb.transform(X)
    true = ((X.toarray()[:, None, :] - A.toarray()[None]) ** 2).sum(-1)
    got = ((zx[:, None, :] - za[None]) ** 2).sum(-1)
    assert np.allclose(got, true, atol=1e-10)
    assert rng is not None


def _check_lean_classifier(est, config, Xt, tied=None) -> None:
    lean = lean_model(models.export_model(est, config.n_features), config.n_features)
    ref = est.predict(Xt)
    if tied is not None:  # see test_lean_regressor_equals_sklearn
        assert tied.mean() < 0.15
        Xt, ref = Xt[np.flatnonzero(~tied)], ref[~tied]
    score, detected = lean.predict_batch(Xt)
    assert np.array_equal(detected, ref == 1)
    dense_score, dense_det = lean.predict_batch(Xt.toarray())
    assert np.array_equal(dense_det, ref == 1)
    # dense = sparse rows, within rounding (k-NN sums distances in another order: 1e-8)
    np.testing.assert_allclose(dense_score, score, rtol=0, atol=1e-6)
    core_score, core_det = lean.predict_batch(Csr.of(Xt))  # core's own sparse rows
    assert np.array_equal(core_det, ref == 1) and np.array_equal(core_score, score)
    single = [lean.predict_sparse(Xt[i].indices.astype(np.intp), Xt[i].data.astype(float))
              for i in range(Xt.shape[0])]
    assert np.array_equal([s[1] for s in single], ref == 1)
    assert np.allclose([s[0] for s in single], score)
    if hasattr(est, 'predict_proba'):
        assert np.allclose(score, est.predict_proba(Xt)[:, 1])


# Every registered method with its paper preset (a new method is checked without editing
# this file), plus the tuned presets of the fast ones.
CLASSIFIER_CASES = sorted({(m, 'paper') for m in registry.CLASSIFIERS}
                          | {('knn', 'tuned'), ('tree', 'tuned'), ('moments', 'tuned'),
                             ('events_moments', 'tuned')})
REGRESSOR_CASES = sorted({(m, 'paper') for m in registry.REGRESSORS}
                         | {('tree', 'tuned'), ('knn', 'tuned'), ('moments', 'tuned')})


@pytest.mark.parametrize('method,preset', CLASSIFIER_CASES)
def test_lean_classifier_equals_sklearn(data, data_events, method, preset) -> None:
    data = _data(method, data, data_events)
    config = data['config']
    est = models.make_classifier(method, preset, config.n_features, shape=config.shape)
    est.fit(data['X'], data['y'])
    tied = None
    if method == 'knn':
        tied = _boundary_ties(data['Xt'], data['X'], est.steps[-1][1].n_neighbors)
    _check_lean_classifier(est, data['config'], data['Xt'], tied)


@pytest.mark.parametrize('method,preset', REGRESSOR_CASES)
def test_lean_regressor_equals_sklearn(data, data_events, method, preset) -> None:
    data = _data(method, data, data_events)
    config = data['config']
    rows = models.regression_rows(data['y'], data['box'])
    est = models.make_regressor(method, preset, config.n_features, shape=config.shape)
    if method == 'gpr':  # a small active set keeps the test fast; 512 cells > 250 rows
        est.set_params(gpr__active_set_size=250)
    est.fit(data['X'][rows], data['box'][rows])
    if method == 'gpr':
        assert est.steps[-1][1].embed_ is not None
    lean = lean_model(models.export_model(est, config.n_features), config.n_features)
    Xt = data['Xt']
    ref = est.predict(Xt)
    exact = method in ('tree', 'moments', *registry.EVENT_METHODS) or (
        method == 'knn' and preset == 'paper')
    tol = {'rtol': 0, 'atol': 0} if exact else {'rtol': 1e-6, 'atol': 1e-6}
    single = np.array([lean.predict_sparse(Xt[i].indices.astype(np.intp),
                                           Xt[i].data.astype(float))
                       for i in range(Xt.shape[0])])
    outputs = [lean.predict_batch(Xt), lean.predict_batch(Xt.toarray()), single,
               lean.predict_batch(Csr.of(Xt))]
    if method == 'knn':
        # Identical training windows (no new valid sample between two scene frames) tie
        # exactly; scikit-learn then picks one by its heap order, the lean predict the
        # lowest training index. Everywhere else the result must be identical.
        k = est.steps[-1][1].n_neighbors
        tied = _boundary_ties(Xt, data['X'][rows], k)
        assert tied.mean() < 0.15
        for out in outputs:
            close = np.isclose(out, ref, rtol=0 if exact else 1e-6, atol=0 if exact else 1e-6)
            differ = ~close.all(axis=1)
            assert not (differ & ~tied).any()
        ref, outputs = ref[~tied], [out[~tied] for out in outputs]
    for out in outputs:
        np.testing.assert_allclose(out, ref, **tol)


def _boundary_ties(Xt, X, k) -> np.ndarray:
    """Rows whose k-th and (k+1)-th nearest rows tie (within scikit-learn's float32)."""
    a, b = Xt.toarray().astype(np.float64), X.toarray().astype(np.float64)
    d = (a * a).sum(1)[:, None] + (b * b).sum(1)[None] - 2 * a @ b.T
    d = np.sort(d, axis=1)
    return np.abs(d[:, k - 1] - d[:, k]) <= 1e-6 * (1 + d[:, k])


def test_moments_on_windows_with_event_columns_ignores_them(data, data_events) -> None:
    """``moments`` on event windows: the same trees as on heatmaps, lean == scikit-learn."""
    config = data_events['config']
    est = models.make_classifier('moments', 'tuned', config.n_features, shape=config.shape)
    est.fit(data_events['X'], data_events['y'])
    _check_lean_classifier(est, config, data_events['Xt'])
    plain = models.make_classifier('moments', 'tuned', data['config'].n_cells,
                                   shape=config.shape).fit(data['X'], data['y'])
    assert np.array_equal(est.predict_proba(data_events['Xt']),
                          plain.predict_proba(data['Xt']))


def test_event_methods_refuse_windows_without_events(data) -> None:
    for method in registry.EVENT_METHODS:
        with pytest.raises(ModelError, match='event features'):
            models.make_classifier(method, 'paper', data['config'].n_cells,
                                   shape=data['config'].shape)


def test_export_refuses_unknown_estimators() -> None:
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline

    est = Pipeline([('lr', LogisticRegression())]).fit(np.eye(4), [0, 1, 0, 1])
    with pytest.raises(ModelError, match='cannot export'):
        models.export_model(est, 4)


def test_heatmap_moments_of_simple_heatmaps() -> None:
    from gaze_object_detector.core.predict import heatmap_moments, moment_names, moments_of

    shape = (4, 4, 2)
    one = heatmap_moments(np.array([0]), np.array([1.0]), shape)
    names = moment_names(3)
    got = dict(zip(names, one))
    assert got['mean_x'] == pytest.approx(0.125) and got['mean_z'] == pytest.approx(0.25)
    assert got['sd_x'] == 0 and got['cells'] == 1 and got['peak'] == 1
    assert got['concentration'] == 1 and got['entropy'] == pytest.approx(0)
    # Two cells at x = 0 and x = 3 (centres 1/8 and 7/8), half each.
    two = dict(zip(names, heatmap_moments(np.array([0, 24]), np.array([0.5, 0.5]), shape)))
    assert two['mean_x'] == pytest.approx(0.5) and two['sd_x'] == pytest.approx(0.375)
    assert two['entropy'] == pytest.approx(np.log(2)) and two['concentration'] == 0.5
    dense = np.zeros((2, 32))
    dense[0, 0], dense[1, [0, 24]] = 1.0, 0.5
    np.testing.assert_array_equal(moments_of(dense, shape), np.stack([one, list(two.values())]))
    assert not heatmap_moments(np.zeros(0, int), np.zeros(0), shape).any()


def test_registry_modules_agree_with_their_names():
    """Each registry line names a module with the roles, presets, make and export it needs."""
    for name, (roles, _module) in registry.METHODS.items():
        mod = method_module(name)
        assert tuple(mod.ROLES) == roles
        for role in roles:
            assert set(mod.PARAMS) == set(registry.PRESETS)
            assert set(mod.PARAMS['tuned'][role]) == set(mod.PARAMS['paper'][role])
            n = 512 + (20 if name in registry.EVENT_METHODS else 0)   # 3D event columns
            pipe = models.make(name, role, 'paper', n, shape=(8, 8, 8))
            assert pipe.gaze_method == name
        assert callable(mod.export)
    assert set(registry.CLASSIFIERS) | set(registry.REGRESSORS) == set(registry.METHODS)
    assert {'knn', 'forest', 'kernel'} == set(KINDS)


def test_registry_imports_without_scikit_learn():
    import subprocess
    import sys

    code = ('import sys; import gaze_object_detector.learning.registry as r; '
            'import gaze_object_detector.core.bundle; '
            "assert 'sklearn' not in sys.modules and 'scipy' not in sys.modules, "
            "sorted(m for m in sys.modules if m.startswith(('sklearn', 'scipy'))); "
            'print(r.CLASSIFIERS)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert 'knn' in proc.stdout


def test_tuned_parameters_are_data_not_globals():
    """A tune candidate is passed to make(); the module's presets stay as they were."""
    before = {k: dict(v) for k, v in method_module('knn').PARAMS['tuned'].items()}
    knn = models.make('knn', 'classifier', 'tuned', 100, params={'n_neighbors': 3})
    assert knn.steps[-1][1].n_neighbors == 3
    assert knn.steps[-1][1].weights == before['classifier']['weights']
    assert method_module('knn').PARAMS['tuned'] == before
    with pytest.raises(ModelError, match='unknown parameter'):
        models.make('knn', 'classifier', 'tuned', 100, params={'leaf': 3})


@pytest.mark.parametrize('method', ['moments', 'events_moments'])
def test_robust_depth_summary_lean_equals_sklearn(data, data_events, method) -> None:
    """``depth='robust'``: the exported forest names its summary; lean == scikit-learn."""
    data = _data(method, data, data_events)
    config, params = data['config'], {'depth': 'robust'}
    clf = models.make_classifier(method, 'tuned', config.n_features, shape=config.shape,
                                 params=params)
    clf.fit(data['X'], data['y'])
    exported = models.export_model(clf, config.n_features)
    assert exported['params']['depth_summary'] == 'robust'
    _check_lean_classifier(clf, config, data['Xt'])
    rows = models.regression_rows(data['y'], data['box'])
    reg = models.make_regressor('moments', 'tuned', config.n_features, shape=config.shape,
                                params=params).fit(data['X'][rows], data['box'][rows])
    lean = lean_model(models.export_model(reg, config.n_features), config.n_features)
    np.testing.assert_allclose(lean.predict_batch(data['Xt']), reg.predict(data['Xt']),
                               rtol=0, atol=0)
    # the robust summary's columns, not the first bundles': the trees split on them
    used = set(np.asarray(exported['arrays']['feature']).tolist()) - {-1}
    assert used and max(used) < len(moment_names(3, 'robust')) + config.n_events


def test_bundles_without_a_depth_summary_read_the_first_summary(data) -> None:
    """A forest exported before ``depth_summary`` existed reads mean_z / sd_z, as it did."""
    config = data['config']
    est = models.make_classifier('moments', 'tuned', config.n_features, shape=config.shape)
    est.fit(data['X'], data['y'])
    exported = models.export_model(est, config.n_features)
    assert 'depth_summary' not in exported['params']
    lean = lean_model(exported, config.n_features)
    assert lean.depth == 'moments'
    assert np.allclose(lean.predict_batch(data['Xt'])[0], est.predict_proba(data['Xt'])[:, 1])
    bad = {**exported, 'params': {**exported['params'], 'depth_summary': 'median'}}
    with pytest.raises(ValueError, match="depth summary 'median'"):
        lean_model(bad, config.n_features)
    with pytest.raises(ModelError, match='depth'):
        models.make_classifier('moments', 'tuned', config.n_features, shape=config.shape,
                               params={'depth': 'median'})
