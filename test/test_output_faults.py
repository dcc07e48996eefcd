"""A full disk and a read-only folder: one ``error:`` line, exit 1, nothing left behind.

The faults are real file systems: a tiny tmpfs (full after a few KB) and a tmpfs remounted
read-only, mounted by the test (root in CI; skipped with the reason where mounting fails).
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import os
from pathlib import Path
import stat
import subprocess

from gaze_object_detector.cli.main import main
import pytest


@contextlib.contextmanager
def _tmpfs(folder: Path, size: str = '32k', read_only: bool = False) -> Iterator[Path]:
    folder.mkdir()
    proc = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(folder)],
                          capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f'cannot mount a tmpfs here: {proc.stderr.strip()}')
    try:
        if read_only:
            subprocess.run(['mount', '-o', 'remount,ro', str(folder)], check=True)
        yield folder
    finally:
        subprocess.run(['umount', '-l', str(folder)], check=False)


@pytest.fixture(scope='module')
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('ds') / 'ds'
    assert main(['simulate', '--out', str(out), '--recordings', '1', '--minutes', '0.5',
                 '--subjects', '1', '--depth-model', 'clean']) == 0   # 3D features need z
    return out


def _one_error_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith('error: ')]
    assert len(errors) == 1 and 'Traceback' not in '\n'.join(err), err
    assert all(w in errors[0] for w in words), errors[0]
    return errors[0]


@pytest.mark.parametrize('verb', ['simulate', 'features', 'import', 'evaluate'])
def test_full_disk_leaves_nothing(verb: str, dataset: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """ENOSPC mid-write: exit 1, one line naming the path and the reason, no leftovers.

    A write() on a full disk raises an OSError that names no file; ``_fs`` names its target.
    """
    with _tmpfs(tmp_path / 'full', '8k' if verb == 'features' else '32k') as mnt:
        out = mnt / 'sub' / 'out'
        args = {'simulate': ['simulate', '--out', str(out), '--recordings', '1',
                             '--minutes', '0.5', '--subjects', '1'],
                'features': ['features', str(dataset), '--window', '100', '--grid', '5',
                             '--out', str(out) + '.npz'],
                'evaluate': ['evaluate', str(dataset), '--methods', 'clf:tree', '--windows',
                             '100', '--grids', '5', '--dims', '2', '--cv', '2', '--group-by',
                             'none', '--out', str(out), '--no-progress'],
                'import': ['import', 'pupil-cloud',
                           str(Path(__file__).parent / 'data' / 'pupil_invisible_example'),
                           '--out', str(out)]}[verb]
        capsys.readouterr()
        assert main(args) == 1
        _one_error_line(capsys, 'No space left on device', 'disk is full', str(mnt))
        left = sorted(mnt.rglob('*'))
        if verb == 'evaluate':   # resumable: its folder stays, with no half-written file
            assert all(p.is_dir() or p.suffix in ('.json', '.npz') for p in left), left
            assert not [p for p in left if p.name.startswith('.')], left
        else:
            assert left == [], left


def test_read_only_output_leaves_nothing(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """EROFS: exit 1, one line naming the folder and the reason."""
    with _tmpfs(tmp_path / 'ro', read_only=True) as mnt:
        capsys.readouterr()
        assert main(['simulate', '--out', str(mnt / 'ds'), '--recordings', '1',
                     '--minutes', '0.2', '--subjects', '1']) == 1
        _one_error_line(capsys, str(mnt), 'Read-only file system')
        assert list(mnt.iterdir()) == []


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@pytest.mark.parametrize('verb', ['predict', 'train', 'features', 'learning-curve', 'demo',
                                  'simulate-compare', 'bench'])
def test_special_file_output_is_refused_even_with_force(verb: str, dataset: Path,
                                                        tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    """A FIFO as the output (as /dev/null would be): one error line, the FIFO unchanged.

    The check comes before any work, so the learning-curve and demo cases run nothing.
    """
    from gaze_object_detector.resources import default_bundle_path

    bundle = str(default_bundle_path(3))
    suffix = {'predict': '.csv', 'train': '.npz', 'features': '.npz',
              'learning-curve': '.png', 'demo': '.png', 'simulate-compare': '.png',
              'bench': '.md'}[verb]
    out = str(_fifo(tmp_path / f'out{suffix}'))
    args = {'predict': ['predict', bundle, str(dataset), '--out', out],
            'train': ['train', str(dataset), '--window', '100', '--grid', '5', '--out', out],
            'features': ['features', str(dataset), '--window', '100', '--grid', '5',
                         '--out', out],
            'learning-curve': ['learning-curve', bundle, '--out', out, '--no-progress'],
            'demo': ['demo', '--plot', out, '--quiet'],
            'simulate-compare': ['simulate-compare', '--out', out],
            'bench': ['bench', 'models', '--quick', '--out', out]}[verb]
    capsys.readouterr()
    assert main([*args, '--force']) == 1
    _one_error_line(capsys, out, 'FIFO', 'not a regular file')
    assert stat.S_ISFIFO(os.stat(out).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == [Path(out).name]


@pytest.mark.parametrize('option', ['--out', '--json'])
def test_learning_curve_keeps_existing_files_and_names_formats(option: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]
                                                               ) -> None:
    """The learning curve: an existing file needs --force; a suffix not written is refused."""
    from gaze_object_detector.resources import default_bundle_path

    bundle = str(default_bundle_path(3))
    gaze = tmp_path / 'gaze.csv'
    gaze.write_text('t_ns,x,y,z\n')
    rows = tmp_path / 'rows.json'
    rows.write_text('[]')
    base = ['learning-curve', bundle, '--no-progress']
    cases = [({'--out': tmp_path / 'a.png', '--json': rows}, 'already exists'),
             ({'--out': tmp_path / 'a.png', '--json': gaze}, 'must end in .json'),
             ({'--out': gaze}, '.png'),
             ({'--out': tmp_path / 'a.pdf'}, 'must end in .png'),
             ({'--out': tmp_path / 'a.png', '--json': tmp_path / 'a.png'}, 'must end in .json'),
             ({'--out': tmp_path / 'a', '--json': tmp_path / 'a.json'}, 'must end in .png')]
    for paths, words in cases:
        if option not in paths:
            continue
        argv = [*base, *(x for k, v in paths.items() for x in (k, str(v)))]
        capsys.readouterr()
        assert main(argv) == 1, argv
        _one_error_line(capsys, words)
    assert gaze.read_text() == 't_ns,x,y,z\n' and rows.read_text() == '[]'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['gaze.csv', 'rows.json']


def test_demo_keeps_existing_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The demo outputs: an existing file needs --force (checked before the run)."""
    gaze = tmp_path / 'gaze.png'
    gaze.write_bytes(b'a recording file')
    for option in ('--overlay', '--plot'):
        capsys.readouterr()
        assert main(['demo', option, str(gaze), '--quiet']) == 1
        _one_error_line(capsys, str(gaze), 'already exists', '--force')
    capsys.readouterr()
    assert main(['demo', '--json', str(gaze), '--quiet']) == 1
    _one_error_line(capsys, 'must end in .json')
    capsys.readouterr()
    assert main(['demo', '--plot', str(tmp_path / 'p.png'), '--json', str(tmp_path / 'p.png'),
                 '--quiet']) == 1
    _one_error_line(capsys, 'must end in .json')
    assert gaze.read_bytes() == b'a recording file'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['gaze.png']
