"""Each class of bad input found by an adversarial run, reproduced through the command line.

Every case runs the real ``gaze-object-detector`` entry point (in-process, or as a process
where a pipe or a ROS node is involved) on real files, and checks the contract: a non-zero
exit with exactly one ``error:`` line (or one ``[FATAL]`` line for a node) and no traceback,
nothing written, and the inputs byte-identical afterwards. Each test names its class.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import zipfile

from gaze_object_detector.cli.main import main
from gaze_object_detector.core.errors import GazeDetectorError
from gaze_object_detector.core.strings import checked_frame_id, MAX_FRAME_ID_CHARS
from gaze_object_detector.data.recording import Recording, write_recording
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT / 'test' / 'data' / 'pupil_invisible_example'
REAL_ID = 'b2345e8e-d5d9-49fe-a6bc-2a04432a24e5'


def _recording(rid: str, seed: int, n: int = 400) -> Recording:
    rng = np.random.default_rng(seed)
    t = 1_600_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    xyz = np.column_stack([rng.uniform(0, 1088, n), rng.uniform(0, 1080, n),
                           rng.uniform(0.5, 5, n)])
    frames = t[::7]
    box_t = frames[10:40]
    boxes = np.tile([300.0, 300.0, 500.0, 520.0], (len(box_t), 1))
    return Recording(rid, 1088, 1080, f's{seed}', t, xyz, frames, box_t, boxes,
                     ('cup',) * len(box_t))


@pytest.fixture(scope='module')
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp('classes') / 'ds'
    for k in range(3):
        write_recording(_recording(f'rec{k}', k), folder)
    return folder


@pytest.fixture
def ds(pristine: Path, tmp_path: Path) -> Path:
    folder = tmp_path / 'ds'
    shutil.copytree(pristine, folder, symlinks=True)
    return folder


def digest(*folders: Path) -> dict[str, str]:
    """SHA-256 of every file (and the target of every link) under ``folders``."""
    out = {}
    for folder in folders:
        paths = [folder] if not folder.is_dir() else sorted(folder.rglob('*'))
        for p in paths:
            if p.is_symlink():
                out[str(p)] = 'link:' + os.readlink(p)
            elif p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def run(argv: list[str]) -> tuple[int, str]:
    """Run the CLI in-process: (exit code, stderr); argparse's exit is an exit code too."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as usage:
            rc = int(usage.code or 0)
    return rc, err.getvalue()


def one_error(argv: list[str], *words: str, inputs: tuple[Path, ...] = (),
              codes: tuple[int, ...] = (1, 2)) -> str:
    """Run ``argv``: a non-zero exit, one ``error:`` line holding ``words``, inputs unchanged."""
    before = digest(*inputs)
    rc, err = run(argv)
    lines = [line for line in err.splitlines() if line.strip()]
    assert 'Traceback' not in err, err
    assert rc in codes, (argv, rc, err)
    errors = [line for line in lines if line.startswith('error: ')]
    assert len(errors) == 1 and len(lines) == 1, (argv, err)
    assert all(w in errors[0] for w in words), (words, errors[0])
    assert digest(*inputs) == before, argv
    return errors[0]


def write_csv(path: Path, header: list[str] | None, rows: list[list[object]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ([','.join(header)] if header else []) + [','.join(str(c) for c in r) for r in rows]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def real_export(tmp_path: Path) -> Path:
    """Copy the real Pupil Cloud example export, to damage it."""
    folder = tmp_path / 'export'
    shutil.copytree(REAL, folder)
    return folder


def marker_mapper(tmp_path: Path, stamp: object = None, rows: int | None = None) -> Path:
    """Write a Marker Mapper enrichment on the real timeseries (first gaze stamp replaced)."""
    world = [line.split(',')[2] for line in
             (REAL / 'world_timestamps.csv').read_text().splitlines()[1:]]
    gaze = [line.split(',')[2] for line in (REAL / 'gaze.csv').read_text().splitlines()[1:]]
    gaze = gaze[:rows] if rows else gaze[300:900]
    if stamp is not None:
        gaze[0] = str(stamp)
    folder = tmp_path / 'mm'
    write_csv(folder / 'gaze.csv', ['section id', 'recording id', 'timestamp [ns]',
                                    'gaze detected on surface'],
              [['sec-1', REAL_ID, t, 'True'] for t in gaze])
    write_csv(folder / 'surface_positions.csv',
              ['section id', 'timestamp [ns]', 'tl x [px]', 'tl y [px]', 'tr x [px]',
               'tr y [px]', 'br x [px]', 'br y [px]', 'bl x [px]', 'bl y [px]'],
              [['sec-1', t, 200, 100, 700, 120, 720, 600, 180, 580] for t in world[40:200]])
    return folder


def face_mapper(tmp_path: Path, stamp: object) -> Path:
    world = [line.split(',')[2] for line in
             (REAL / 'world_timestamps.csv').read_text().splitlines()[1:]]
    gaze = [line.split(',')[2] for line in (REAL / 'gaze.csv').read_text().splitlines()[1:]]
    folder = tmp_path / 'fm'
    write_csv(folder / 'gaze_on_face.csv',
              ['section id', 'recording id', 'timestamp [ns]', 'gaze on face'],
              [['sec-1', REAL_ID, t, 'True'] for t in gaze[300:900]])
    faces = [['sec-1', REAL_ID, t, 100, 100, 600, 600] for t in world[40:200]]
    faces[0][2] = stamp
    write_csv(folder / 'face_positions.csv', ['section id', 'recording id', 'timestamp [ns]',
                                              'p1 x [px]', 'p1 y [px]', 'p2 x [px]',
                                              'p2 y [px]'], faces)
    return folder


# ------------------------------------------------------------------ 1: importer numbers


def test_class1_importer_numbers_are_range_checked(tmp_path: Path) -> None:
    boxes = write_csv(tmp_path / 'b.csv', ['frame', 'x1', 'y1', 'x2', 'y2', 'label'],
                      [[3, 10, 10, 50, 50, 'cup']])
    out = tmp_path / 'out'
    one_error(['import', 'pupil-cloud', REAL, '--out', out, '--boxes', boxes,
               '--box-frame-base', '99999999999999999999'], '--box-frame-base',
              inputs=(REAL, boxes))
    mm = marker_mapper(tmp_path, stamp='1e20')
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out', out],
              'mm/gaze.csv:2', 'timestamp 1e20 is outside', inputs=(mm, REAL))
    fm = face_mapper(tmp_path, stamp='1e20')
    one_error(['import', 'pupil-cloud-face-mapper', fm, '--timeseries', REAL, '--out', out],
              'face_positions.csv:2', 'outside [0, 2**62)', inputs=(fm, REAL))
    assert not out.exists()


@pytest.mark.parametrize('size', [['abc', 720], [float('inf'), 720], [None, 720], [0, 720],
                                  [2 ** 40, 720]])
def test_class1_intrinsics_resolution_is_range_checked(tmp_path: Path, size: list) -> None:
    msgpack = pytest.importorskip('msgpack')
    export = tmp_path / 'rec' / 'exports' / '000'
    write_csv(export / 'gaze_positions.csv', ['gaze_timestamp', 'norm_pos_x', 'norm_pos_y',
                                              'confidence'],
              [[100 + k / 100, 0.5, 0.5, 0.9] for k in range(50)])
    write_csv(export / 'world_timestamps.csv', ['# timestamps [seconds]'],
              [[100 + k / 30] for k in range(15)])
    (tmp_path / 'rec' / 'world.intrinsics').write_bytes(
        msgpack.packb({'version': 1, 'cam': {'resolution': size}}))
    one_error(['import', 'pupil-player-surface', export, '--surface', 'A', '--out',
               tmp_path / 'out'], 'world.intrinsics: resolution', inputs=(tmp_path / 'rec',))


# ------------------------------------------------------------------ 2: numeric options


@pytest.mark.parametrize('argv, words', [
    (['train', '{ds}', '--cv', '1', '--out', '{out}/b.npz'], ['--cv', "'1'"]),
    (['train', '{ds}', '--cv', '-3', '--out', '{out}/b.npz'], ['--cv', '[2, 100] or 0']),
    (['train', '{ds}', '--seed', str(2 ** 70), '--out', '{out}/b.npz'], ['--seed']),
    (['simulate', '--out', '{out}/sim', '--seed', '-1'], ['--seed']),
    (['evaluate', '{ds}', '--jobs', '0', '--out', '{out}/ev'], ['--jobs', 'or -1']),
    (['evaluate', '{ds}', '--cv', '1', '--out', '{out}/ev'], ['--cv']),
    (['bundle', '--max-bundle-mb', 'inf'], ['--max-bundle-mb']),
    (['bundle', '--max-bundle-mb', 'nan'], ['--max-bundle-mb']),
    (['replay', '{ds}', '--depth', '99999999999999'], ['--depth', '1_000_000']),
    (['features', '{ds}', '--window', '40', '--grid', str(10 ** 12), '--out', '{out}/f.npz'],
     ['--grid']),
    (['simulate', '--out', '{out}/sim', '--object-share', 'nan'], ['--object-share']),
])
def test_class2_numeric_options_are_validated(ds: Path, tmp_path: Path, argv: list[str],
                                              words: list[str]) -> None:
    out = tmp_path / 'out'
    out.mkdir()
    argv = [a.format(ds=ds, out=out) for a in argv]
    one_error(argv, 'error: argument', *words, inputs=(ds,), codes=(2,))
    assert not any(out.iterdir())


# ------------------------------------------------------------------ 4: bad ROS arguments


@pytest.mark.parametrize('ros_args', [['--params-file', '/nonexistent.yaml'],
                                      ['--params-file', '{bad}'], ['-p', 'x']])
def test_class4_bad_ros_arguments_are_one_fatal_line(tmp_path: Path,
                                                     ros_args: list[str]) -> None:
    pytest.importorskip('rclpy')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n', encoding='utf-8')
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(1 + os.getpid() % 100)}
    proc = subprocess.run(
        [sys.executable, '-m', 'gaze_object_detector.cli.main', 'detector', '--ros-args',
         *[a.format(bad=bad) for a in ros_args]],
        capture_output=True, text=True, timeout=60, env=env)
    output = proc.stdout + proc.stderr
    fatal = [line for line in output.splitlines() if '[FATAL]' in line]
    assert proc.returncode == 1 and 'Traceback' not in output, output
    assert len(fatal) == 1 and 'cannot start: bad ROS arguments' in fatal[0], output
    assert ' '.join(ros_args[:1]) in fatal[0]


# ------------------------------------------------------------------ 5: resume


def _evaluate(ds: Path, out: Path) -> list[str]:
    return ['evaluate', ds, '--methods', 'clf:tree', '--windows', '40', '--grids', '4',
            '--dims', '2', '--cv', '2', '--group-by', 'none', '--out', out, '--no-progress']


@pytest.mark.parametrize('content', ['[1]', '{"signature": 5}', 'null', '"x"', '{',
                                     'SIGNATURE_WITH_BAD_FIELDS'])
def test_class5_resume_redoes_a_damaged_result_file(ds: Path, tmp_path: Path,
                                                    content: str) -> None:
    out = tmp_path / 'ev'
    assert run(_evaluate(ds, out))[0] == 0
    (result,) = (out / 'results').glob('*.json')
    good = json.loads(result.read_text())
    if content == 'SIGNATURE_WITH_BAD_FIELDS':   # the right signature, unusable figures
        content = json.dumps({**good, 'mean': 'x', 'metrics': 3})
    result.write_text(content)
    before = digest(ds)
    rc, err = run(_evaluate(ds, out))
    assert rc == 0 and 'Traceback' not in err, err
    assert json.loads(result.read_text())['mean'] == pytest.approx(good['mean'], nan_ok=True)
    assert digest(ds) == before


# ------------------------------------------------------------------ 7: evaluate --out


@pytest.mark.parametrize('where', ['same', 'inside', 'parent'])
def test_class7_evaluate_out_may_not_touch_the_dataset(ds: Path, where: str) -> None:
    out = {'same': ds, 'inside': ds / 'rec0', 'parent': ds.parent}[where]
    one_error(_evaluate(ds, out), 'output folder', inputs=(ds,))
    assert sorted(p.name for p in ds.iterdir()) == ['rec0', 'rec1', 'rec2']


# ------------------------------------------------------------------ 8: --force and inputs


def test_class8_import_force_never_replaces_its_input(ds: Path, tmp_path: Path) -> None:
    tracks = write_csv(tmp_path / 'gt.txt', None,
                       [[k, 1, 300, 300, 200, 220, 1, 1, 1.0] for k in range(1, 40)])
    one_error(['import', 'box-tracks', tracks, '--gaze', ds / 'rec0', '--out', ds, '--force'],
              'is the input', inputs=(ds, tracks))


def test_class8_force_keeps_a_users_file_in_a_recording(tmp_path: Path) -> None:
    out = tmp_path / 'ds'
    assert run(['import', 'pupil-cloud', REAL, '--out', out])[0] == 0
    (folder,) = out.iterdir()
    (folder / 'notes.txt').write_text('my notes\n')
    one_error(['import', 'pupil-cloud', REAL, '--out', out, '--force'], 'notes.txt',
              'not part of a recording', inputs=(out,))


# ------------------------------------------------------------------ 9: unusable output


def test_class9_header_only_gaze_is_not_a_successful_import(tmp_path: Path) -> None:
    export = real_export(tmp_path)
    gaze = export / 'gaze.csv'
    gaze.write_text(gaze.read_text().splitlines()[0] + '\n')
    one_error(['import', 'pupil-cloud', export, '--out', tmp_path / 'out'],
              '0 gaze sample(s)', inputs=(export,))
    assert not (tmp_path / 'out').exists()


def test_class9_duplicate_pupil_core_stamps_are_not_a_successful_import(tmp_path: Path) -> None:
    gaze = write_csv(tmp_path / 'gaze_positions.csv',
                     ['gaze_timestamp', 'norm_pos_x', 'norm_pos_y', 'confidence'],
                     [[12.5, 0.5, 0.5, 0.9]] * 20)
    one_error(['import', 'pupil-core', gaze, '--resolution', '1280', '720', '--out',
               tmp_path / 'out'], '1 gaze sample(s)', inputs=(gaze,))
    assert not (tmp_path / 'out').exists()


def test_class9_one_row_marker_mapper_is_not_a_successful_import(tmp_path: Path) -> None:
    mm = marker_mapper(tmp_path, rows=1)
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'gaze sample(s); a recording needs at least 2',
              inputs=(mm, REAL))
    assert not (tmp_path / 'out').exists()


# ------------------------------------------------------------------ 10: silent changes


def test_class10_fractional_ns_timestamp_is_an_error(tmp_path: Path) -> None:
    export = real_export(tmp_path)
    gaze = export / 'gaze.csv'
    lines = gaze.read_text().splitlines()
    cells = lines[3].split(',')
    cells[2] += '.9'
    lines[3] = ','.join(cells)
    gaze.write_text('\n'.join(lines) + '\n')
    one_error(['import', 'pupil-cloud', export, '--out', tmp_path / 'out'],
              'gaze.csv:4', 'not an integer timestamp', inputs=(export,))


def test_class10_negative_enrichment_timestamp_is_an_error(tmp_path: Path) -> None:
    mm = marker_mapper(tmp_path, stamp=-5)
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'mm/gaze.csv:2', 'outside [0, 2**62)', inputs=(mm, REAL))


def test_class10_broken_symlink_info_json_is_an_error(tmp_path: Path) -> None:
    export = real_export(tmp_path)
    (export / 'info.json').unlink()
    (export / 'info.json').symlink_to(tmp_path / 'gone.json')
    one_error(['import', 'pupil-cloud', export, '--out', tmp_path / 'out'],
              'info.json: broken symbolic link', inputs=(export,))


def test_class10_nan_confidence_and_threshold_2_are_refused(ds: Path, tmp_path: Path) -> None:
    gaze = write_csv(tmp_path / 'gaze_positions.csv',
                     ['gaze_timestamp', 'norm_pos_x', 'norm_pos_y', 'confidence'],
                     [[12.5 + k / 100, 0.5, 0.5, 0.9] for k in range(20)])
    one_error(['import', 'pupil-core', gaze, '--resolution', '1280', '720', '--min-confidence',
               'nan', '--out', tmp_path / 'out'], '--min-confidence', inputs=(gaze,))
    one_error(['predict', ROOT / 'models' / 'gaze_3d.npz', ds, '--out', tmp_path / 'p.csv',
               '--threshold', '2'], '--threshold', 'in [0, 1]', inputs=(ds,))


def test_class10_bundle_whose_grid_does_not_fit_its_models_is_refused(ds: Path,
                                                                      tmp_path: Path) -> None:
    bundle = tmp_path / 'b.npz'
    assert run(['train', ds, '--window', '40', '--grid', '4', '--dims', '2', '--out',
                bundle])[0] == 0
    with np.load(bundle) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays['__metadata__'].tobytes().decode())
    meta['feature_config']['grid'] = 8   # claims 64 cells; the forest was fitted on 16
    arrays['__metadata__'] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    with zipfile.ZipFile(bundle, 'w') as zf:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.save(buf, arr)
            zf.writestr(f'{name}.npy', buf.getvalue())
    digest_hex = hashlib.sha256(bundle.read_bytes()).hexdigest()
    (tmp_path / 'b.npz.sha256').write_text(f'{digest_hex}  b.npz\n')
    one_error(['bundle', bundle], 'trained on 16 features', inputs=(bundle,))


# ------------------------------------------------------------------ 11: messages


def test_class11_closed_pipe_is_not_an_error(tmp_path: Path) -> None:
    cmd = (f'{sys.executable} -m gaze_object_detector.cli.main bundle '
           f'{ROOT / "models" / "gaze_3d.npz"} | true; echo "rc=${{PIPESTATUS[0]}}" >&2')
    proc = subprocess.run(['bash', '-c', cmd], capture_output=True, text=True, timeout=120)
    assert proc.stderr.strip().splitlines()[-1] == 'rc=0', proc.stderr
    assert 'error' not in proc.stderr.lower(), proc.stderr


def test_class11_fifo_and_symlink_loop_are_named(tmp_path: Path) -> None:
    mm = marker_mapper(tmp_path)
    surface = mm / 'surface_positions.csv'
    saved = surface.read_bytes()
    surface.unlink()
    os.mkfifo(surface)
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'is a FIFO (named pipe)')
    surface.unlink()
    surface.symlink_to(surface)
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'symbolic link loop')
    surface.unlink()
    surface.write_bytes(saved)


def test_class11_non_utf8_and_open_quote_name_their_line(tmp_path: Path) -> None:
    mm = marker_mapper(tmp_path)
    gaze = mm / 'gaze.csv'
    lines = gaze.read_bytes().split(b'\n')
    lines[4] = lines[4].replace(b'True', b'Tr\xffue')
    gaze.write_bytes(b'\n'.join(lines))
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'gaze.csv:5: not UTF-8', inputs=(mm,))
    lines[4] = lines[4].replace(b'Tr\xffue', b'"True')          # a quote never closed
    gaze.write_bytes(b'\n'.join(lines))
    one_error(['import', 'pupil-cloud-marker-mapper', mm, '--timeseries', REAL, '--out',
               tmp_path / 'out'], 'gaze.csv:5: bad CSV', inputs=(mm,))


def test_class11_output_path_that_is_a_file(tmp_path: Path) -> None:
    out = tmp_path / 'a_file'
    out.write_text('mine\n')
    one_error(['import', 'pupil-cloud', REAL, '--out', out], str(out), 'is a file',
              inputs=(out,))
    one_error(['simulate', '--out', out / 'sub', '--recordings', '1', '--minutes', '0.1'],
              str(out), 'is a file', inputs=(out,))


def test_class11_warnings_before_an_error_are_one_line_each() -> None:
    """A NumPy RuntimeWarning on the way to an error: one warning line, then one error line."""
    import argparse

    from gaze_object_detector.cli.run import run_command

    def failing(args: argparse.Namespace) -> int:
        np.nanmean(np.full(3, np.nan))           # RuntimeWarning: Mean of empty slice
        raise GazeDetectorError('the real problem')

    parser = argparse.ArgumentParser()
    parser.set_defaults(func=failing)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert run_command(parser, []) == 1
    assert err.getvalue().splitlines() == ['warning: RuntimeWarning: Mean of empty slice',
                                           'error: the real problem']


# ------------------------------------------------------------------ 12: unbounded strings


def test_class12_frame_id_is_capped() -> None:
    assert checked_frame_id('scene_camera') == 'scene_camera'
    assert checked_frame_id('f' * MAX_FRAME_ID_CHARS) == 'f' * MAX_FRAME_ID_CHARS
    with pytest.raises(GazeDetectorError, match=r'frame_id of 10000000 characters; at most 256'):
        checked_frame_id('x' * 10_000_000)


# ------------------------------------------------------------------ also


def test_symlinked_duplicate_recording_is_refused(ds: Path, tmp_path: Path) -> None:
    (ds / 'rec9').symlink_to(ds / 'rec0')
    for argv in (['inspect', ds], ['train', ds, '--window', '40', '--grid', '4', '--dims', '2',
                                   '--out', tmp_path / 'b.npz']):
        one_error(argv, 'rec9: is the same folder as', inputs=(ds,))
    assert not (tmp_path / 'b.npz').exists()


def test_a_dataset_given_twice_is_refused(ds: Path, tmp_path: Path) -> None:
    (tmp_path / 'again').symlink_to(ds)
    for second in (ds, tmp_path / 'again'):
        argv = ['train', ds, second, '--window', '40', '--grid', '4', '--dims', '2',
                '--out', tmp_path / 'b.npz']
        one_error(argv, f'dataset {second} is given twice', inputs=(ds,))
    assert not (tmp_path / 'b.npz').exists()


def test_gaze_without_z_column_is_refused(ds: Path) -> None:
    gaze = ds / 'rec1' / 'gaze.csv'
    rows = [line.rsplit(',', 1)[0] for line in gaze.read_text().splitlines()]
    gaze.write_text('\n'.join(rows) + '\n')
    one_error(['inspect', ds], 'rec1/gaze.csv:1: missing column(s)', "['z']", inputs=(ds,))
