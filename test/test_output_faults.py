"""A full disk and a read-only folder: one ``error:`` line, exit 1, nothing left behind.

The faults are real file systems: a tiny tmpfs (full after a few KB) and a tmpfs remounted
read-only, mounted by the test (root in CI; skipped with the reason where mounting fails).
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
from pathlib import Path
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
