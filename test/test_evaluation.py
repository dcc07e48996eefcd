"""The evaluation grid (reports, resume, grouped folds) and the train/predict commands."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
import shutil

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.bundle import load_bundle
from gaze_object_detector.core.errors import FeatureConfigError, ModelError
from gaze_object_detector.core.heatmap import FeatureConfig
from gaze_object_detector.core.labels import (labelled_windows, outside_intervals,
                                              protocol_intervals)
from gaze_object_detector.data.recording import read_dataset
from gaze_object_detector.data.simulate.dataset import simulate_dataset
from gaze_object_detector.learning import evaluation as ev
from gaze_object_detector.learning.operating import CLASSIFIER_METRICS
import numpy as np
import pytest


@pytest.fixture(scope='module')
def dataset(tmp_path_factory) -> Path:
    """Four simulated 20 s recordings of two subjects, written in the native layout."""
    out = tmp_path_factory.mktemp('ds') / 'sim'
    simulate_dataset(out, recordings=4, minutes=1 / 3, subjects=2, seed=5, progress=False)
    return out


def test_evaluate_writes_reports_and_resumes(dataset, tmp_path) -> None:
    out = tmp_path / 'eval'
    args = (dataset, out, ['knn', 'tree'], ['knn'], [100], [4, 6], [2], ['none', 'recording'])
    first = ev.evaluate(*args, cv=3, stride=2, progress=False)
    n_tasks = 2 * 2 * 3  # grids x schemes x (2 classifiers + 1 regressor)
    assert (first['computed'], first['skipped']) == (n_tasks, 0)
    results = sorted((out / 'results').glob('*.json'))
    assert len(results) == n_tasks
    with open(out / 'results.csv') as fh:
        rows = list(csv.DictReader(fh))
    n_clf = len(CLASSIFIER_METRICS)
    assert len(rows) == 2 * 2 * (2 * n_clf + 4)  # classifier figures + four MAE per regressor
    for name in ('accuracy', 'majority', 'balanced_accuracy', 'roc_auc', 'frame_roc_auc',
                 'precision', 'recall', 'frame_accuracy'):
        values = [float(r['mean']) for r in rows if r['metric'] == name]
        assert len(values) == 2 * 2 * 2 and all(0.0 <= a <= 1.0 for a in values), name
    majority = {(r['method'], r['grid'], r['scheme']): float(r['mean'])
                for r in rows if r['metric'] == 'majority'}
    assert len(set(majority.values())) >= 1 and min(majority.values()) >= 0.5
    flips = [r for r in rows if r['metric'] == 'flips_per_min']
    assert all((r['mean'] == 'nan') == (r['scheme'] == 'none') for r in flips)
    tables = (out / 'tables.md').read_text()
    assert '| 2D | knn |' in tables and '| 2D | tree |' in tables
    assert 'accuracy beside baselines' in tables and 'frame AUC' in tables
    assert '| 2D | knn | recording | G=' in tables
    assert 'T=100 = 0.5 s' in tables and 'recording: worst' in tables
    assert (out / 'accuracy.png').read_bytes()[:4] == b'\x89PNG'
    mtimes = {p: p.stat().st_mtime_ns for p in results}
    second = ev.evaluate(*args, cv=3, stride=2, progress=False)
    assert (second['computed'], second['skipped']) == (0, n_tasks)
    assert {p: p.stat().st_mtime_ns for p in results} == mtimes
    results[0].unlink()
    third = ev.evaluate(*args, cv=3, stride=2, progress=False)
    assert (third['computed'], third['skipped']) == (1, n_tasks - 1)
    # A result made with other settings (here: another number of folds) is recomputed.
    fourth = ev.evaluate(dataset, out, ['knn'], [], [100], [4], [2], ['none'], cv=2,
                         stride=2, progress=False)
    assert (fourth['computed'], fourth['skipped']) == (1, 0)
    assert not list(out.rglob('*.tmp'))


def test_grouped_folds_never_share_a_recording(dataset) -> None:
    data = ev.cached_windows(dataset, FeatureConfig(dims=2, grid=5, window=100),
                             dataset.parent / 'cache')
    again = ev.cached_windows(dataset, FeatureConfig(dims=2, grid=5, window=100),
                              dataset.parent / 'cache')  # from the cache file
    assert np.array_equal(again.X.toarray(), data.X.toarray())
    assert np.array_equal(again.box, data.box, equal_nan=True)
    assert list(again.recording) == list(data.recording)
    groups = data.recording
    for train, test in ev.folds(len(groups), groups, 'recording', 5):
        assert not set(groups[train]) & set(groups[test])
    for train, test in ev.folds(len(groups), data.subject, 'subject', 5):
        assert not set(data.subject[train]) & set(data.subject[test])
    mixed = ev.folds(len(groups), groups, 'none', 5)
    assert any(set(groups[tr]) & set(groups[te]) for tr, te in mixed)
    with pytest.raises(ModelError, match='2 or more groups'):
        ev.folds(10, np.array(['a'] * 10), 'recording', 5)
    with pytest.raises(ModelError, match='unknown grouping'):
        ev.plan(['knn'], [], [100], [5], [2], ['by-day'])


def test_train_and_predict_commands(dataset, tmp_path, capsys) -> None:
    bundle = tmp_path / 'b.npz'
    assert main(['train', str(dataset), '--classifier', 'tree', '--regressor', 'tree',
                 '--window', '100', '--grid', '5', '--dims', '2', '--cv', '2',
                 '--out', str(bundle)]) == 0
    text = capsys.readouterr().out
    assert 'cv by_recording' in text and 'cv random' in text
    out = tmp_path / 'pred.csv'
    assert main(['predict', str(bundle), str(dataset), '--out', str(out)]) == 0
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    recs = read_dataset(dataset)
    config = FeatureConfig(dims=2, grid=5, window=100, width=recs[0].width,
                           height=recs[0].height)
    win = labelled_windows(recs, config)
    label = win.label
    assert len(rows) == len(win)
    assert [r['recording'] for r in rows] == list(win.recording)
    assert [int(r['t_end']) for r in rows] == win.t_end.tolist()
    assert [int(r['true_label']) for r in rows] == label.tolist()
    assert {r['detected'] for r in rows} <= {'0', '1'}
    cx = np.array([float(r['cx']) for r in rows])
    assert ((cx >= -1) & (cx <= recs[0].width + 1)).mean() > 0.99
    assert main(['bundle', str(bundle)]) == 0
    assert 'forest' in capsys.readouterr().out


def test_cli_reports_bad_input(dataset, tmp_path, capsys) -> None:
    assert main(['evaluate', str(dataset), '--methods', 'lasso', '--out',
                 str(tmp_path / 'e')]) == 1
    assert 'unknown method' in capsys.readouterr().err
    assert main(['bundle', str(tmp_path / 'missing.npz')]) == 1
    assert 'bundle not found' in capsys.readouterr().err


def test_bundle_command_paths_and_checksum(dataset, tmp_path, capsys) -> None:
    """A folder is not 'not found'; --write-checksum verifies the bundle before sealing it."""
    assert main(['bundle', str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert 'is a directory' in err and 'not found' not in err
    from gaze_object_detector.resources import default_bundle_path

    copy = tmp_path / 'copy.npz'
    copy.write_bytes(default_bundle_path(2).read_bytes())
    assert main(['bundle', str(copy)]) == 1
    assert 'checksum file copy.npz.sha256 is missing' in capsys.readouterr().err
    assert main(['bundle', '--write-checksum', str(copy)]) == 0
    assert 'wrote' in capsys.readouterr().out
    assert main(['bundle', str(copy)]) == 0
    junk = tmp_path / 'junk.npz'
    junk.write_text('not a bundle\n')
    assert main(['bundle', '--write-checksum', str(junk)]) == 1
    assert 'not a model bundle' in capsys.readouterr().err
    assert not (tmp_path / 'junk.npz.sha256').exists()
    assert main(['bundle', str(copy), '--max-bundle-mb', '0.1']) == 1
    assert 'limit' in capsys.readouterr().err


def _copy_dataset(src: Path, dst: Path, change=None) -> Path:
    """Copy a dataset; ``change(index, meta)`` edits each recording.json."""
    shutil.copytree(src, dst)
    for i, meta_path in enumerate(sorted(dst.glob('*/recording.json'))):
        if change is not None:
            meta = json.loads(meta_path.read_text())
            change(i, meta)
            meta_path.write_text(json.dumps(meta))
    return dst


def test_protocol_phase_windows_leave_training_and_evaluation(dataset, tmp_path) -> None:
    recs = read_dataset(dataset)
    config = FeatureConfig(dims=2, grid=5, window=100, width=recs[0].width,
                           height=recs[0].height)
    keep = labelled_windows(recs, config, 'keep')
    drop = labelled_windows(recs, config, 'drop')
    assert 0 < len(drop) < len(keep)
    for rec in recs:
        for lo, hi in rec.meta['protocol'].values():
            mine = drop.recording == rec.recording_id
            assert not ((drop.t_first[mine] <= hi) & (drop.t_end[mine] >= lo)).any()
    # Every kept window that overlaps no phase survives.
    mine = [keep.recording == r.recording_id for r in recs]
    assert len(drop) == int(sum(outside_intervals(keep.t_first[m], keep.t_end[m],
                                                  protocol_intervals(r)).sum()
                                for r, m in zip(recs, mine)))
    bad = dataclasses.replace(recs[0], meta={'protocol': {'calibration': [5, 'x']}})
    with pytest.raises(FeatureConfigError, match='protocol'):
        labelled_windows([bad], config, 'drop')
    # The evaluation's results depend on the setting: changing it recomputes.
    out = tmp_path / 'eval'
    args = (dataset, out, ['tree'], [], [100], [4], [2], ['recording'])
    first = ev.evaluate(*args, cv=2, stride=3, progress=False)
    again = ev.evaluate(*args, cv=2, stride=3, progress=False,
                        options=ev.GridOptions(protocol_phases='keep'))
    assert first['computed'] == again['computed'] == 1
    assert first['results'][0]['n_windows'] < again['results'][0]['n_windows']
    assert again['results'][0]['protocol_phases'] == 'keep'


def test_scenario_shift_reports_both_directions(dataset, tmp_path, capsys) -> None:
    def tag(i, meta):
        if i >= 2:
            meta['scenario'] = 'tabletop'

    mixed = _copy_dataset(dataset, tmp_path / 'mixed', tag)
    out = tmp_path / 'shift'
    assert main(['evaluate', str(mixed), '--methods', 'clf:tree', '--windows', '100',
                 '--grids', '4', '--dims', '2', '--cv', '2', '--group-by', 'recording',
                 '--stride', '3', '--train-scenario', 'walk', '--test-scenario', 'tabletop',
                 '--no-progress', '--out', str(out)]) == 0
    results = {json.loads(p.read_text())['scheme']: json.loads(p.read_text())
               for p in (out / 'results').glob('*.json')}
    assert set(results) == {'recording', 'walk->tabletop', 'tabletop->walk'}
    n = {s: r['n_windows'] for s, r in results.items()}
    # k-fold within walk sees the walk recordings only; a shift fold counts all windows.
    assert 0 < n['recording'] < n['walk->tabletop'] == n['tabletop->walk']
    tables = (out / 'tables.md').read_text()
    assert '| walk->tabletop | G=4 T=100 |' in tables
    assert '| tabletop->walk | G=4 T=100 |' in tables
    assert 'walk->tabletop: worst' in tables
    capsys.readouterr()
    assert main(['evaluate', str(mixed), '--methods', 'clf:tree', '--windows', '100',
                 '--grids', '4', '--dims', '2', '--train-scenario', 'walk',
                 '--test-scenario', 'kitchen', '--no-progress', '--out',
                 str(tmp_path / 'x')]) == 1
    assert "no windows of scenario 'kitchen'" in capsys.readouterr().err
    assert main(['evaluate', str(mixed), '--train-scenario', 'walk', '--out',
                 str(tmp_path / 'y')]) == 1
    assert 'together' in capsys.readouterr().err


def test_train_stores_operating_point_and_refuses_to_overwrite(dataset, tmp_path,
                                                               capsys) -> None:
    bundle = tmp_path / 'b.npz'
    base = ['train', str(dataset), '--window', '100', '--grid', '4', '--dims', '2',
            '--stride', '2']
    assert main(base + ['--cv', '2', '--out', str(bundle)]) == 0
    text = capsys.readouterr().out
    assert 'operating point: detected = score >' in text and 'flag filter defaults' in text
    loaded = load_bundle(bundle)
    meta = loaded.metadata
    assert meta['protocol_phases'] == 'drop' and '--protocol-phases drop' in meta['command']
    assert loaded.threshold == meta['threshold'] and 0.0 <= loaded.threshold <= 1.0
    assert set(meta['flag_filter']) == {'min_on_s', 'min_off_s', 'tau_s', 'hysteresis'}
    for name in ('majority', 'balanced_accuracy', 'roc_auc', 'precision', 'recall',
                 'frame_roc_auc', 'frame_majority', 'flips_per_min', 'truth_flips_per_min'):
        assert name in meta['cv']['by_recording'], name
    before = bundle.read_bytes(), (tmp_path / 'b.npz.sha256').read_bytes()
    assert main(base + ['--out', str(bundle)]) == 1
    assert 'already exists (use --force' in capsys.readouterr().err
    assert (bundle.read_bytes(), (tmp_path / 'b.npz.sha256').read_bytes()) == before
    assert main(base + ['--out', str(bundle), '--force']) == 0
    capsys.readouterr()
    assert load_bundle(bundle).threshold is None  # no --cv: the classifier's own rule
    inside = dataset / 'model.npz'
    assert main(base + ['--out', str(inside)]) == 1
    assert 'lies inside the input' in capsys.readouterr().err and not inside.exists()


def test_features_and_predict_refuse_outputs_over_inputs(dataset, tmp_path, capsys) -> None:
    copy = _copy_dataset(dataset, tmp_path / 'ds')
    gaze = next(copy.glob('*/gaze.csv'))
    original = gaze.read_bytes()
    feat = ['features', str(copy), '--window', '100', '--grid', '4', '--dims', '2']
    assert main(feat + ['--out', str(gaze)]) == 1
    assert 'lies inside the input' in capsys.readouterr().err
    assert main(feat + ['--out', str(gaze), '--force']) == 1
    capsys.readouterr()
    assert gaze.read_bytes() == original
    out = tmp_path / 'f.npz'
    assert main(feat + ['--out', str(out)]) == 0
    capsys.readouterr()
    with np.load(out) as z:
        assert str(z['protocol_phases']) == 'drop' and len(z['frame_label']) == len(z['label'])
    assert main(feat + ['--out', str(out)]) == 1
    assert 'already exists' in capsys.readouterr().err
    assert main(feat + ['--out', str(out), '--force', '--protocol-phases', 'keep']) == 0
    capsys.readouterr()
    from gaze_object_detector.resources import default_bundle_path

    shipped = default_bundle_path(2)
    pred = tmp_path / 'p.csv'
    pred.write_text('keep me\n')
    assert main(['predict', str(shipped), str(copy), '--out', str(pred)]) == 1
    assert 'already exists' in capsys.readouterr().err and pred.read_text() == 'keep me\n'
    assert main(['predict', str(shipped), str(copy), '--out', str(copy / 'p.csv')]) == 1
    assert 'lies inside the input' in capsys.readouterr().err


def test_predict_without_a_full_window_is_an_error(dataset, tmp_path, capsys) -> None:
    from gaze_object_detector.resources import default_bundle_path

    short = _copy_dataset(dataset, tmp_path / 'short')
    for gaze in short.glob('*/gaze.csv'):
        lines = gaze.read_text().splitlines()
        gaze.write_text('\n'.join(lines[:50]) + '\n')  # 49 samples: no window of 0.5 s+
    out = tmp_path / 'p.csv'
    assert main(['predict', str(default_bundle_path(2)), str(short), '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and 'no scene frame has a full window' in err
    assert not out.exists()


def test_train_names_recordings_of_another_resolution(dataset, tmp_path, capsys) -> None:
    def resize(i, meta):
        if i == 3:
            meta['width'], meta['height'] = 1280, 720

    mixed = _copy_dataset(dataset, tmp_path / 'mixed', resize)
    assert main(['train', str(mixed), '--window', '100', '--grid', '4', '--dims', '2',
                 '--out', str(tmp_path / 'b.npz')]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and err.startswith('error:')
    rid = sorted(p.parent.name for p in mixed.glob('*/recording.json'))[3]
    assert 'differ in resolution' in err and f'{rid} (1280x720)' in err
    assert not (tmp_path / 'b.npz').exists()


def test_several_datasets_train_and_evaluate_as_one(dataset, tmp_path, capsys) -> None:
    """Two folders with the same recording ids (two simulator runs) stay apart."""
    walk = _copy_dataset(dataset, tmp_path / 'walk')

    def tabletop(i, meta):
        meta['scenario'] = 'tabletop'

    table = _copy_dataset(dataset, tmp_path / 'tabletop', tabletop)
    bundle = tmp_path / 'both.npz'
    assert main(['train', str(walk), str(table), '--window', '100', '--grid', '4', '--dims',
                 '2', '--stride', '3', '--out', str(bundle)]) == 0
    capsys.readouterr()
    ids = load_bundle(bundle).metadata['training']['recordings']
    assert len(ids) == 8 and len(set(ids)) == 8
    assert {i.split('.')[0] for i in ids} == {'walk', 'tabletop'}
    out = tmp_path / 'e'
    summary = ev.evaluate([walk, table], out, ['tree'], [], [100], [4], [2], ['recording'],
                          cv=2, stride=3, progress=False,
                          options=ev.GridOptions('drop', 'tabletop', 'walk'))
    schemes = {r['scheme'] for r in summary['results']}
    assert schemes == {'recording', 'tabletop->walk', 'walk->tabletop'}


def test_classifier_label_window_or_frame(dataset, tmp_path, capsys) -> None:
    """``--label frame`` trains the classifier on the newest frame's box flag (stored)."""
    recs = read_dataset(dataset)
    config = FeatureConfig(dims=2, grid=4, window=100)
    win = labelled_windows(recs, config)
    assert win.target('window') is win.label and win.target('frame') is win.frame_label
    assert (win.label != win.frame_label).any()  # the two labels differ on this data
    with pytest.raises(ValueError, match="unknown classifier label 'box'"):
        win.target('box')
    fitted = {}
    for label in ('window', 'frame'):
        bundle = tmp_path / f'{label}.npz'
        assert main(['train', str(dataset), '--window', '100', '--grid', '4', '--dims', '2',
                     '--classifier', 'tree', '--label', label, '--out', str(bundle)]) == 0
        assert f'label {label})' in capsys.readouterr().out
        meta = load_bundle(bundle).metadata
        assert meta['classifier']['label'] == label and f'--label {label}' in meta['command']
        assert meta['training']['positive'] == int(win.target(label).sum())
        fitted[label] = load_bundle(bundle).predict(win.X)[1]
    # Each classifier fits its own target better than the other's.
    for own, other in (('window', 'frame'), ('frame', 'window')):
        assert (fitted[own] == win.target(own)).mean() > (fitted[own] == win.target(other)).mean()
    # evaluate: the paper's label keeps the signature results were stored under.
    plain, frame = ev.GridOptions(), ev.GridOptions(label='frame')
    assert 'label' not in plain.describe() and frame.describe().endswith(' label=frame')
    out = tmp_path / 'eval'
    assert main(['evaluate', str(dataset), '--methods', 'clf:tree', '--windows', '100',
                 '--grids', '4', '--dims', '2', '--cv', '2', '--group-by', 'recording',
                 '--label', 'frame', '--out', str(out), '--no-progress']) == 0
    assert "frame label (the newest frame's box flag)" in capsys.readouterr().out
    result = json.loads(next((out / 'results').glob('*.json')).read_text())
    assert result['label'] == 'frame' and 'label=frame' in result['signature']


def test_evaluate_event_methods_use_the_cameras_events_config(dataset, tmp_path) -> None:
    """Evaluate event methods on windows with the event columns, as ``train`` does.

    The folds' figures are those of the training code on those windows.
    """
    from gaze_object_detector.learning.methods import with_events
    from gaze_object_detector.learning.training import fold_scores

    out = tmp_path / 'eval'
    summary = ev.evaluate(dataset, out, ['events', 'events_moments'], ['events_moments'],
                          [100], [4], [2], ['recording'], cv=2, stride=2, progress=False)
    assert (summary['computed'], summary['skipped']) == (3, 0)
    plain = FeatureConfig(dims=2, grid=4, window=100)
    win = ev.cached_windows(dataset, plain, out / 'cache', 2, 'drop', ('events_moments',))
    recs = read_dataset(dataset)
    config = with_events(dataclasses.replace(plain, width=recs[0].width,
                                             height=recs[0].height), 'events_moments')
    assert win.X.shape[1] == config.n_features > config.n_cells
    assert ev.cached_windows(dataset, plain, out / 'cache', 2).X.shape[1] == config.n_cells
    path = out / 'results' / 'd2_g4_t100_classifier_events_moments_recording.json'
    result = json.loads(path.read_text())
    expect = fold_scores(win, 'classifier', 'events_moments', 'recording', 2, 'paper',
                         shape=config.shape, full=True)
    np.testing.assert_allclose(result['fold_scores'], expect, rtol=0, atol=1e-12,
                               equal_nan=True)
