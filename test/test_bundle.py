"""Bundles: round trip, every bad-file case raises BundleError, the shipped models load."""

from __future__ import annotations

import json
from pathlib import Path
import zipfile

from gaze_object_detector import resources
from gaze_object_detector.core import bundle as bd
from gaze_object_detector.core.checksum import sha256_of
from gaze_object_detector.core.detector import window_cells
from gaze_object_detector.core.errors import BundleError, FeatureConfigError
from gaze_object_detector.core.heatmap import FeatureConfig, SlidingHeatmap
from gaze_object_detector.core.labels import labelled_windows
from gaze_object_detector.data.simulate.dataset import simulate_recordings
from gaze_object_detector.learning.sparse import to_scipy
from gaze_object_detector.learning.training import fit_bundle
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest


@pytest.fixture(scope='module')
def recs() -> list:
    """Three simulated 30 s recordings."""
    return simulate_recordings(3, minutes=0.5, subjects=2, seed=11)


@pytest.fixture(scope='module')
def saved(recs, tmp_path_factory) -> tuple:
    """Save a bagged-trees + KNN bundle; return it and its path."""
    config = FeatureConfig(dims=3, grid=6, window=150)
    bundle = fit_bundle(recs[:2], config, 'tree', 'knn', metadata={'note': 'test'})
    path = bd.save_bundle(bundle, tmp_path_factory.mktemp('b') / 'model.npz')
    return bundle, path


def one_window(bundle, idx, val, threshold=None, box=True):
    """One row of the offline windows through ``Bundle.predict_window``, the node's path.

    The row's cells and its event columns (dense) go in apart, as ``OnlineDetector``
    gives them. Returns the score, the raw flag and the box (NaN: the regressor did not run:
    ``box`` False and nothing detected).
    """
    idx, val = np.asarray(idx, np.intp), np.asarray(val, np.float32)
    n, n_events = bundle.config.n_cells, bundle.config.n_events
    cells = idx < n
    events = None
    if n_events:
        events = [0.0] * n_events
        for i, v in zip(idx[~cells].tolist(), val[~cells].tolist()):
            events[i - n] = v
    raw = []

    def decide(flag, score):
        raw.append(flag)
        return flag or box

    score, _flag, out = bundle.predict_window(idx[cells], val[cells], events, threshold,
                                              decide)
    return score, raw[0], np.full(4, np.nan) if out is None else out


def test_round_trip_predicts_the_same(saved, recs) -> None:
    bundle, path = saved
    loaded = bd.load_bundle(path)
    assert loaded.config == bundle.config and loaded.path == path
    assert loaded.metadata['note'] == 'test'
    assert loaded.metadata['training']['simulated'] is True
    assert loaded.metadata['feature_config'] == bundle.config.to_dict()
    win = labelled_windows(recs[2:], bundle.config)
    a, b = bundle.predict(win.X), loaded.predict(win.X)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    clf, _reg = bundle.estimators  # KNN ties: see test_models
    np.testing.assert_array_equal(b[1], clf.predict(to_scipy(win.X)) == 1)
    one = one_window(loaded, win.X[5].indices, win.X[5].data)
    assert one[0] == b[0][5] and one[1] == b[1][5]
    np.testing.assert_array_equal(one[2], b[2][5])
    text = loaded.describe()
    assert 'knn' in text and 'forest' in text and 'simulated=True' in text
    # No temporary files are left beside the bundle.
    assert sorted(p.name for p in path.parent.iterdir()) == ['model.npz', 'model.npz.sha256']
    digest = path.with_name('model.npz.sha256').read_text().split()
    assert digest[1] == 'model.npz' and len(digest[0]) == 64


def test_online_heatmap_feeds_predict_window(saved, recs) -> None:
    bundle, path = saved
    loaded = bd.load_bundle(path)
    rec = recs[2]
    hm = SlidingHeatmap(loaded.config)
    for t, (x, y, z) in zip(rec.gaze_t[:400], rec.gaze_xyz[:400]):
        hm.push(int(t), x, y, z)
    idx, val = window_cells(hm, loaded)
    score, detected, box = one_window(loaded, idx, val)
    ref = bundle.predict(hm.features()[None, :])
    assert score == ref[0][0] and detected == ref[1][0]
    np.testing.assert_array_equal(box, ref[2][0])
    with pytest.raises(FeatureConfigError, match='cells'):
        loaded.predict(np.zeros((1, 7), np.float32))


def _copy(path: Path, tmp: Path, data: bytes | None = None) -> Path:
    out = tmp / 'copy.npz'
    out.write_bytes(path.read_bytes() if data is None else data)
    bd.sidecar_path(out).write_text(bd.sidecar_path(path).read_text())
    return out


def _reseal(path: Path) -> None:
    bd.sidecar_path(path).write_text(f'{sha256_of(path)}  {path.name}\n')


def test_missing_file_and_missing_checksum(saved, tmp_path) -> None:
    with pytest.raises(BundleError, match='bundle not found'):
        bd.load_bundle(tmp_path / 'nothing.npz')
    out = _copy(saved[1], tmp_path)
    bd.sidecar_path(out).unlink()
    with pytest.raises(BundleError, match='checksum file .* is missing'):
        bd.load_bundle(out)
    assert bd.load_bundle(out, verify=False).config == saved[0].config


def test_truncated_and_altered_files_fail_the_checksum(saved, tmp_path) -> None:
    raw = saved[1].read_bytes()
    with pytest.raises(BundleError, match='SHA-256 mismatch'):
        bd.load_bundle(_copy(saved[1], tmp_path, raw[:len(raw) // 2]))
    altered = bytearray(raw)
    altered[len(raw) // 3] ^= 0x01
    with pytest.raises(BundleError, match='truncated or altered'):
        bd.load_bundle(_copy(saved[1], tmp_path, bytes(altered)))


def test_not_a_bundle(saved, tmp_path) -> None:
    junk = tmp_path / 'junk.npz'
    junk.write_bytes(b'this is not a zip archive at all')
    _reseal(junk)
    with pytest.raises(BundleError, match='not a model bundle'):
        bd.load_bundle(junk)
    plain = tmp_path / 'plain.npz'
    np.savez(plain, a=np.arange(3))
    _reseal(plain)
    with pytest.raises(BundleError, match='no __metadata__'):
        bd.load_bundle(plain)
    with pytest.raises(BundleError, match='must end in .npz'):
        bd.save_bundle(saved[0], tmp_path / 'model.pkl')


def _rewrite_metadata(src: Path, dst: Path, change) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, 'w') as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == '__metadata__.npy':
                with np.load(src, allow_pickle=False) as z:
                    meta = json.loads(z['__metadata__'].tobytes().decode())
                change(meta)
                tmp = dst.with_name('meta.npy')
                np.save(tmp, np.frombuffer(json.dumps(meta).encode(), np.uint8))
                data = tmp.read_bytes()
                tmp.unlink()
            zout.writestr(item, data)
    _reseal(dst)
    return dst


def test_incompatible_config_and_newer_format(saved, tmp_path) -> None:
    def grid(meta):
        meta['feature_config']['grid'] = 9

    with pytest.raises(BundleError, match='do not fit the feature config'):
        bd.load_bundle(_rewrite_metadata(saved[1], tmp_path / 'g.npz', grid))

    def bad_field(meta):
        meta['feature_config']['dims'] = 4

    with pytest.raises(BundleError, match='incompatible feature config'):
        bd.load_bundle(_rewrite_metadata(saved[1], tmp_path / 'd.npz', bad_field))

    def newer(meta):
        meta['format_version'] = 99

    with pytest.raises(BundleError, match='upgrade gaze_object_detector'):
        bd.load_bundle(_rewrite_metadata(saved[1], tmp_path / 'v.npz', newer))
    expected = FeatureConfig(dims=3, grid=6, window=300)
    with pytest.raises(BundleError, match='window'):
        bd.load_bundle(saved[1], config=expected)


@pytest.mark.parametrize('dims', [2, 3])
def test_shipped_default_bundles_load_and_predict(dims) -> None:
    path = resources.default_bundle_path(dims)
    assert path.parent.name == 'models' and path.is_file()
    bundle = bd.load_bundle(path)
    assert bundle.config.dims == dims
    assert bundle.metadata['training']['simulated'] is True
    rec = simulate_recordings(1, minutes=0.25, subjects=1, seed=99)[0]
    win = labelled_windows([rec], bundle.config)
    score, detected, box = bundle.predict(win.X[:50])
    assert score.shape == (50,) and box.shape == (50, 4) and np.isfinite(box).all()
    for i in (3, 17, 41):
        one = one_window(bundle, win.X[i].indices, win.X[i].data)
        assert one[0] == score[i] and one[1] == detected[i]
        np.testing.assert_array_equal(one[2], box[i])
    with pytest.raises(BundleError, match='dims'):
        resources.default_bundle_path(4)
    # Trained as a deployment sees it (issue 13): protocol phases dropped, both scenarios,
    # and an operating point and flag filter chosen on the training folds.
    meta = bundle.metadata
    assert meta['protocol_phases'] == 'drop'
    assert {r.split('.')[0].split('_')[0] for r in meta['training']['recordings']} == \
        {'walk', 'tabletop'}
    assert 0.0 < bundle.threshold < 1.0 and bundle.threshold == meta['threshold']
    assert set(bundle.flag_filter) == {'min_on_s', 'min_off_s', 'tau_s', 'hysteresis'}
    np.testing.assert_array_equal(detected, score > bundle.threshold)


def test_threshold_from_metadata_setter_and_argument(saved, recs, tmp_path) -> None:
    bundle, path = saved
    win = labelled_windows(recs[2:], bundle.config)
    score, default, _box = bundle.predict(win.X)
    cut = float(np.median(score))

    def with_threshold(meta):
        meta['threshold'] = cut
        meta['flag_filter'] = {'min_on_s': 0.2, 'min_off_s': 0.5}

    loaded = bd.load_bundle(_rewrite_metadata(path, tmp_path / 't.npz', with_threshold))
    assert loaded.threshold == cut
    assert loaded.flag_filter == {'min_on_s': .2, 'min_off_s': .5, 'tau_s': 0, 'hysteresis': 0}
    assert 'detected = score >' in loaded.describe()
    s2, detected, _b = loaded.predict(win.X)
    np.testing.assert_array_equal(s2, score)
    np.testing.assert_array_equal(detected, score > cut)
    i = int(np.argmax(score > cut))
    one = one_window(loaded, win.X[i].indices, win.X[i].data)
    assert one[1] is True and one_window(
        loaded, win.X[i].indices, win.X[i].data, threshold=1.0)[1] is False
    np.testing.assert_array_equal(loaded.predict(win.X, threshold=-1.0)[1], True)
    loaded.threshold = None
    np.testing.assert_array_equal(loaded.predict(win.X)[1], default)
    with pytest.raises(BundleError, match='threshold'):
        loaded.threshold = float('inf')


def test_saved_files_get_the_usual_mode(saved) -> None:
    import os
    import stat

    umask = os.umask(0)
    os.umask(umask)
    mode = stat.S_IMODE(saved[1].stat().st_mode)
    assert mode == 0o666 & ~umask


# ------------------------------------------------------------------ hostile files (fuzz)

@pytest.fixture(scope='module')
def small(recs, tmp_path_factory) -> bytes:
    """Return the bytes of a small tree + KNN bundle (2D grid 4) to corrupt."""
    bundle = fit_bundle(recs[:1], FeatureConfig(dims=2, grid=4, window=100), 'tree', 'knn')
    return bd.save_bundle(bundle, tmp_path_factory.mktemp('small') / 'small.npz').read_bytes()


def _sealed(tmp: Path, data: bytes, name: str = 'fuzz.npz') -> Path:
    path = tmp / name
    path.write_bytes(data)
    _reseal(path)
    return path


def _loads_or_bundle_error(path: Path, **kwargs) -> None:
    """Load the file: either it works or it raises BundleError; nothing else may escape."""
    try:
        bundle = bd.load_bundle(path, **kwargs)
    except BundleError as err:
        assert str(err).startswith('bundle ') and '\n' not in str(err)
        return
    bundle.predict(np.full((1, bundle.config.n_cells), 1.0 / bundle.config.n_cells))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.integers(0, 10**9), st.integers(0, 7)), min_size=1,
                      max_size=4))
def test_bit_flips_with_a_recomputed_checksum_raise_only_bundle_errors(small, tmp_path,
                                                                       flips) -> None:
    data = bytearray(small)
    for pos, bit in flips:
        data[pos % len(data)] ^= 1 << bit
    _loads_or_bundle_error(_sealed(tmp_path, bytes(data)))


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, 10**9))
def test_truncation_with_a_recomputed_checksum_raises_bundle_error(small, tmp_path,
                                                                   cut) -> None:
    data = small[:cut % len(small)]
    with pytest.raises(BundleError):
        bd.load_bundle(_sealed(tmp_path, data))


def _declare_size(data: bytes, size: int) -> bytes:
    """Rewrite the uncompressed size of every member in the central directory."""
    out = bytearray(data)
    pos = out.find(b'PK\x01\x02')
    while pos >= 0:
        out[pos + 24:pos + 28] = size.to_bytes(4, 'little')
        pos = out.find(b'PK\x01\x02', pos + 4)
    return bytes(out)


def test_huge_declared_sizes_are_refused_before_reading(small, tmp_path) -> None:
    with pytest.raises(BundleError, match='limit'):
        bd.load_bundle(_sealed(tmp_path, _declare_size(small, 0xFFFF_FFF0)))
    with pytest.raises(BundleError, match='CRC|declares'):  # under the limit but a lie
        bd.load_bundle(_sealed(tmp_path, _declare_size(small, 1000)))


def test_a_zip_bomb_is_refused_by_its_declared_size(tmp_path) -> None:
    bomb = tmp_path / 'bomb.npz'
    with zipfile.ZipFile(bomb, 'w', zipfile.ZIP_DEFLATED) as zf:
        with zf.open('__metadata__.npy', 'w') as fh:
            fh.write(b'\x93NUMPY\x01\x00v\x00{"descr": "|u1", "fortran_order": False, '
                     b'"shape": (67108864,), }'.ljust(127, b' ') + b'\n')
            block = bytes(1 << 20)
            for _ in range(64):
                fh.write(block)
    assert bomb.stat().st_size < 1_000_000
    _reseal(bomb)
    with pytest.raises(BundleError, match='limit'):
        bd.load_bundle(bomb)
    with pytest.raises(BundleError, match='limit'):
        bd.load_bundle(bomb, max_bytes=10_000_000)


def test_npy_header_larger_than_its_data_is_refused(tmp_path) -> None:
    path = tmp_path / 'hdr.npz'
    header = (b'\x93NUMPY\x01\x00v\x00{"descr": "<f8", "fortran_order": False, '
              b'"shape": (1000000000000,), }')
    with zipfile.ZipFile(path, 'w') as zf:
        zf.writestr('__metadata__.npy', header.ljust(127, b' ') + b'\n' + bytes(16))
    _reseal(path)
    with pytest.raises(BundleError, match='header declares'):
        bd.load_bundle(path)


@pytest.mark.parametrize('change', [
    lambda m: m.update(models=[]), lambda m: m.update(models={'classifier': []}),
    lambda m: m['models']['classifier'].update(arrays='left'),
    lambda m: m['models']['classifier'].update(kind=['forest']),
    lambda m: m['models']['classifier'].update(params=[1]),
    lambda m: m.update(feature_config=[1, 2]), lambda m: m.update(feature_config=7),
    lambda m: m.update(cv=[1]), lambda m: m.update(training='x'),
    lambda m: m.update(format_version=True),
    lambda m: m.update(threshold='high'), lambda m: m.update(threshold=True),
    lambda m: m.update(threshold=float('nan')), lambda m: m.update(flag_filter=[0.1]),
    lambda m: m.update(flag_filter={'min_on_s': -1}),
    lambda m: m.update(flag_filter={'min_off_s': 1e9}),
])
def test_odd_metadata_values_raise_bundle_error(saved, tmp_path, change) -> None:
    with pytest.raises(BundleError):
        bd.load_bundle(_rewrite_metadata(saved[1], tmp_path / 'm.npz', change))


def test_text_file_and_folder_say_what_they_are(tmp_path) -> None:
    text = tmp_path / 'notes.npz'
    text.write_text('hello, this is text\n')
    _reseal(text)
    with pytest.raises(BundleError, match='not a model bundle') as info:
        bd.load_bundle(text)
    assert 'pickled' not in str(info.value)
    folder = tmp_path / 'folder.npz'
    folder.mkdir()
    with pytest.raises(BundleError, match='is a directory'):
        bd.load_bundle(folder)


def test_write_checksum_seals_a_loadable_bundle_only(saved, tmp_path) -> None:
    out = _copy(saved[1], tmp_path)
    bd.sidecar_path(out).unlink()
    assert bd.write_checksum(out) == bd.sidecar_path(out)
    assert bd.load_bundle(out).config == saved[0].config
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(saved[1].read_bytes()[:1000])
    with pytest.raises(BundleError):
        bd.write_checksum(bad)
    assert not bd.sidecar_path(bad).exists()


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.integers(0, 10**9), min_size=1, max_size=3))
def test_cli_bundle_on_corrupt_files_prints_one_error_line(small, tmp_path, capsys,
                                                           flips) -> None:
    from gaze_object_detector.cli.main import main

    data = bytearray(small)
    for pos in flips:
        data[pos % len(data)] ^= 0x10
    path = _sealed(tmp_path, bytes(data))
    code = main(['bundle', str(path)])
    out = capsys.readouterr()
    if code != 0:
        assert code == 1 and 'Traceback' not in out.err
        lines = out.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: bundle ')


def test_box_skipped_when_nothing_detected(saved, recs) -> None:
    """The online path's shortcut: no regressor when not detected; else the same box."""
    bundle, _path = saved
    win = labelled_windows(recs[2:], bundle.config)
    score, detected, box = bundle.predict(win.X)
    assert detected.any() and not detected.all()
    for i in range(0, len(detected), max(1, len(detected) // 40)):
        row = win.X[i]
        s, d, b = one_window(bundle, row.indices, row.data, box=False)
        assert s == score[i] and d == detected[i]
        if d:
            np.testing.assert_array_equal(b, box[i])
        else:
            assert np.isnan(b).all()


def test_cli_bundle_probe_and_card_of_the_shipped_bundles(capsys) -> None:
    """``bundle --probe`` runs the probe streams; ``--card`` prints the stored --cv figures."""
    from gaze_object_detector.cli.main import main
    from gaze_object_detector.data.simulate import probe
    from gaze_object_detector.learning.bundle_report import object_share

    path3, path2 = resources.default_bundle_path(3), resources.default_bundle_path(2)
    assert main(['bundle', '--probe', '--card', str(path3), str(path2)]) == 0
    out = capsys.readouterr().out
    rows = {line.split('|')[1].strip(): line for line in out.splitlines()
            if line.startswith('| `')}
    shipped = bd.load_bundle(path3)
    assert f'| `{path3.name}` | frame | {shipped.threshold:.3f} |' in out   # the card row
    fixation = object_share(shipped, 'fixation')
    scan = object_share(shipped, 'scan')
    assert f'{100 * fixation:.1f} % / ' in out and f'{100 * scan:.1f} % / ' in out
    # The node test's goal holds for the shipped default without DDS too.
    assert probe.meets_goal('fixation', fixation) and probe.meets_goal('scan', scan)
    assert len(rows) == 2 and out.count('| met |') >= 1


def test_probe_streams() -> None:
    from gaze_object_detector.core.errors import SimulationError
    from gaze_object_detector.data.simulate import probe

    t, xyz = probe.stream('fixation', np.random.default_rng(0), 1600, 1200)
    assert t.dtype == np.int64 and len(t) == 600 and np.all(np.diff(t) == 5_000_000)
    centre = xyz[:, :2].mean(axis=0)
    np.testing.assert_allclose(centre, [500 * 1600 / 1088, 520 * 1200 / 1080], atol=5.0)
    _, scan = probe.stream('scan', np.random.default_rng(0))
    assert len(np.unique(np.round(scan[::40, 2], 6))) == 15   # a new point every 0.2 s
    assert np.all((scan[:, 2] >= 2.0) & (scan[:, 2] <= 12.0))
    with pytest.raises(SimulationError, match='unknown stream'):
        probe.stream('saccade', np.random.default_rng(0))


def test_unusable_checksum_files_and_links_are_named(saved, tmp_path) -> None:
    """An empty or malformed sidecar, a broken link and a link loop each say what they are."""
    copy = _copy(saved[1], tmp_path)
    for text in ('', '\n', 'not-a-digest  copy.npz\n'):
        bd.sidecar_path(copy).write_text(text)
        with pytest.raises(BundleError, match='holds no SHA-256 digest'):
            bd.load_bundle(copy)
    broken = tmp_path / 'broken.npz'
    broken.symlink_to(tmp_path / 'nowhere.npz')
    loop = tmp_path / 'loop.npz'
    loop.symlink_to(loop)
    for link in (broken, loop):
        with pytest.raises(BundleError, match='a broken or looping symbolic link'):
            bd.load_bundle(link)
