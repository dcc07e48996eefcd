"""The atomic writers of ``_fs``: all or nothing, on real files."""

from pathlib import Path

from gaze_object_detector import _fs
import pytest


def test_atomic_file_replaces_only_on_success(tmp_path: Path) -> None:
    """A failed write leaves the old file and no temporary behind."""
    target = tmp_path / 'out.txt'
    _fs.atomic_write_text(target, 'old')
    with pytest.raises(RuntimeError):
        with _fs.atomic_file(target) as fh:
            fh.write('half')
            raise RuntimeError('boom')
    assert target.read_text() == 'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.txt']
    _fs.atomic_write_bytes(target, b'new')
    assert target.read_bytes() == b'new'


def test_atomic_dir_and_stale_temporaries(tmp_path: Path) -> None:
    """A folder appears complete or not at all; a killed run's leftovers are found by kind."""
    target = tmp_path / 'rec'
    with _fs.atomic_dir(target, kind='rec') as tmp:
        (tmp / 'a').write_text('1')
        assert not target.exists()
        assert _fs.stale_temporaries(tmp_path, 'rec') == [tmp]
    assert (target / 'a').read_text() == '1'
    with pytest.raises(KeyboardInterrupt):
        with _fs.atomic_dir(target, kind='rec') as tmp:
            (tmp / 'b').write_text('2')
            raise KeyboardInterrupt
    assert sorted(p.name for p in target.iterdir()) == ['a']
    leftover = tmp_path / '.rec.x1.rec.tmp'
    leftover.mkdir()
    (tmp_path / '.other.x2.sim.tmp').mkdir()
    assert _fs.remove_stale_temporaries(tmp_path, 'rec') == [leftover]
    assert [p.name for p in _fs.stale_temporaries(tmp_path)] == ['.other.x2.sim.tmp']


def test_check_output_refuses_inputs_and_existing(tmp_path: Path) -> None:
    """Output equal to, containing or inside an input is refused; existing needs force."""
    from gaze_object_detector.core.errors import OutputError

    data = tmp_path / 'ds'
    (data / 'rec00').mkdir(parents=True)
    (data / 'rec00' / 'gaze.csv').write_text('x')
    link = tmp_path / 'alias'
    link.symlink_to(data)
    for out, word in ((data, 'is the input'), (tmp_path, 'contains the input'),
                      (data / 'rec00' / 'gaze.csv', 'inside the input'),
                      (link / 'bags', 'inside the input')):
        with pytest.raises(OutputError, match=word):
            _fs.check_output(out, [data], force=True)
    existing = tmp_path / 'f.npz'
    existing.write_bytes(b'1')
    with pytest.raises(OutputError, match='already exists'):
        _fs.check_output(existing, [data])
    assert _fs.check_output(existing, [data], force=True) == existing
    assert _fs.check_output(tmp_path / 'new', [data]) == tmp_path / 'new'


def test_special_files_are_never_replaced(tmp_path: Path) -> None:
    """A FIFO (and a device node, where mknod is allowed) is refused by every writer.

    Only paths under tmp_path: nothing under /dev is ever written.
    """
    import os
    import stat

    from gaze_object_detector.core.errors import OutputError

    fifo = tmp_path / 'pipe.npz'
    os.mkfifo(fifo)
    specials = [fifo]
    try:
        os.mknod(tmp_path / 'null.csv', 0o600 | stat.S_IFCHR, os.makedev(1, 3))
        specials.append(tmp_path / 'null.csv')
    except (OSError, PermissionError):   # not root, or a file system without devices
        pass
    for special in specials:
        for force in (False, True):
            with pytest.raises(OutputError, match='not a regular file'):
                _fs.check_output(special, force=force)
        with pytest.raises(OutputError, match='never replaced'):
            _fs.atomic_write_bytes(special, b'x')
        with pytest.raises(OutputError, match='never replaced'):
            with _fs.atomic_dir(special):
                pass
        assert not stat.S_ISREG(os.stat(special).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in specials)


def test_atomic_files_write_all_or_none(tmp_path: Path) -> None:
    """Several outputs: a failure while writing any leaves every target as it was."""
    old = tmp_path / 'a.png'
    old.write_bytes(b'old')
    with pytest.raises(RuntimeError):
        with _fs.atomic_files([old, tmp_path / 'b.json']) as (fa, fb):
            fa.write(b'new')
            raise RuntimeError('the JSON could not be made')
    assert old.read_bytes() == b'old' and sorted(tmp_path.iterdir()) == [old]
    with _fs.atomic_files([old, tmp_path / 'b.json']) as (fa, fb):
        fa.write(b'new')
        fb.write(b'{}')
    assert old.read_bytes() == b'new' and (tmp_path / 'b.json').read_bytes() == b'{}'


def test_check_outputs_suffix_and_one_file_each(tmp_path: Path) -> None:
    """The suffix names the format written; two options may not name one file."""
    from gaze_object_detector.core.errors import OutputError

    for name in ('curve.pdf', 'curve.jpg', 'curve'):
        with pytest.raises(OutputError, match=r'must end in \.png'):
            _fs.check_outputs({'--out': (tmp_path / name, ('.png',))})
    with pytest.raises(OutputError, match='--json .* is also --out'):
        _fs.check_outputs({'--out': (tmp_path / 'x.png', ('.png', '.json')),
                           '--json': (tmp_path / 'x.png', ('.png', '.json'))})
    _fs.check_outputs({'--out': (tmp_path / 'x.png', ('.png',)), '--json': (None, ('.json',))})
