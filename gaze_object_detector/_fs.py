"""Atomic file and folder writes: the package's one implementation.

Every writer of the package puts its output under a hidden temporary name in the target's
folder and renames it into place when complete, so a reader sees the old output or the new
one, never half of one, and a failed write (an exception, a full disk, Ctrl-C) leaves nothing
behind: not the temporary, and not the folders the write created for it. Temporaries are
named ``.<name>.<random>.<kind>.tmp``; :func:`stale_temporaries` finds those left by a killed
process so a later run can remove them.

Standard library only, so every layer may use it.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import contextlib
import os
from pathlib import Path
import shutil
import stat
import tempfile
from typing import Any, IO

TMP_SUFFIX = '.tmp'


def make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; return those created, deepest first."""
    created = []
    probe = folder
    while not probe.exists() and probe != probe.parent:
        created.append(probe)
        probe = probe.parent
    folder.mkdir(parents=True, exist_ok=True)
    return created


def remove_if_empty(folders: Iterable[Path]) -> None:
    """Remove the folders (deepest first) that are still empty; ignore the others."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            break


def default_mode(path: Path, folder: bool = False) -> None:
    """Give a file (0600) or folder (0700) made by mkstemp/mkdtemp the umask's default mode."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, (0o777 if folder else 0o666) & ~umask)


def special_file(path: Path | str) -> str | None:
    """Return what ``path`` is if it is neither a regular file nor a folder, else None.

    A FIFO, a device node or a socket (symlinks followed): no writer may replace one, with
    ``--force`` or without (``--out /dev/null --force`` as root would replace the machine's
    ``/dev/null`` by a regular file).
    """
    try:
        mode = os.stat(path).st_mode
    except OSError:   # missing, a dangling symlink, no permission: not a special file
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return {stat.S_IFIFO: 'a FIFO (named pipe)', stat.S_IFCHR: 'a character device',
            stat.S_IFBLK: 'a block device', stat.S_IFSOCK: 'a socket'}.get(
                stat.S_IFMT(mode), 'not a regular file')


def refuse_special(path: Path, what: str = 'output') -> None:
    """Raise OutputError if ``path`` is a FIFO, a device or a socket (:func:`special_file`)."""
    kind = special_file(path)
    if kind is not None:
        from gaze_object_detector.core.errors import OutputError

        raise OutputError(f'{what} {path} is {kind}, not a regular file: it is never '
                          f'replaced, even with --force; choose another {what}')


def name_target(err: BaseException, path: Path) -> None:
    """Name ``path`` in an OSError that names no file (a write() on a full disk names none)."""
    if isinstance(err, OSError) and err.filename is None:
        err.filename = str(path)


@contextlib.contextmanager
def atomic_file(path: Path | str, mode: str = 'w', encoding: str | None = 'utf-8',
                newline: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success fsync it and rename it to ``path``.

    ``mode`` is ``'w'`` (text) or ``'wb'`` (binary). On any exception the temporary is
    removed and ``path`` is untouched.
    """
    path = Path(path)
    refuse_special(path)
    created = make_parents(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix=f'.file{TMP_SUFFIX}',
                                   dir=path.parent)
    except BaseException:
        remove_if_empty(created)
        raise
    try:
        binary = 'b' in mode
        with os.fdopen(fd, mode, encoding=None if binary else encoding,
                       newline=None if binary else newline) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        default_mode(Path(tmp))
        refuse_special(path)   # made while we wrote: still never replaced
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        remove_if_empty(created)
        name_target(err, path)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return ``path``."""
    with atomic_file(path, 'wb') as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return ``path``."""
    with atomic_file(path, 'w') as fh:
        fh.write(text)
    return Path(path)


def replace_folder(new: Path, target: Path) -> None:
    """Move the complete folder ``new`` to ``target``, replacing an existing one.

    The old folder is first renamed aside and removed only after ``new`` is in place, so
    ``target`` is at every moment either the old or the new complete folder (or, between
    the two renames, briefly absent), never a mixture.
    """
    if target.exists():
        trash = Path(tempfile.mkdtemp(prefix=f'.{target.name}.', suffix=f'.old{TMP_SUFFIX}',
                                      dir=target.parent))
        os.rename(target, trash / 'old')
        os.rename(new, target)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.rename(new, target)


@contextlib.contextmanager
def atomic_dir(target: Path | str, kind: str = 'dir') -> Iterator[Path]:
    """Yield an empty hidden folder beside ``target``; on success it replaces ``target``.

    ``kind`` names the writer in the temporary's name (``.<target>.<random>.<kind>.tmp``), so
    :func:`stale_temporaries` can find the leftovers of a killed run of the same kind. On any
    exception the temporary is removed and ``target`` is untouched.
    """
    target = Path(target)
    refuse_special(target)
    created = make_parents(target.parent)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f'.{target.name}.', suffix=f'.{kind}{TMP_SUFFIX}',
                                    dir=target.parent))
    except BaseException:
        remove_if_empty(created)
        raise
    try:
        default_mode(tmp, folder=True)
        yield tmp
        refuse_special(target)
        replace_folder(tmp, target)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_if_empty(created)
        name_target(err, target)
        raise


def stale_temporaries(folder: Path | str, kind: str | None = None,
                      prefix: str | None = None) -> list[Path]:
    """Hidden temporaries of this module in ``folder`` (of one ``kind``, or any).

    ``prefix``: only those of one target, ``.<prefix>.<random>.<kind>.tmp``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    suffix = f'.{kind}{TMP_SUFFIX}' if kind else TMP_SUFFIX
    start = f'.{prefix}.' if prefix is not None else '.'
    return sorted(p for p in folder.iterdir()
                  if p.name.startswith(start) and p.name.endswith(suffix))


def remove_paths(paths: Iterable[Path]) -> list[Path]:
    """Remove files and folders (a folder with what it holds); return them."""
    removed = list(paths)
    for path in removed:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    return removed


def remove_stale_temporaries(folder: Path | str, kind: str | None = None,
                             prefix: str | None = None) -> list[Path]:
    """Remove the temporaries :func:`stale_temporaries` finds; return what was removed."""
    return remove_paths(stale_temporaries(folder, kind, prefix))


def _resolved(path: Path | str) -> Path:
    return Path(os.path.realpath(os.path.abspath(path)))


def check_output(out: Path | str, inputs: Iterable[Path | str] = (), force: bool = False,
                 what: str = 'output', suffixes: tuple[str, ...] = ()) -> Path:
    """Check an output before any work: the one output rule of every verb that writes.

    ``out`` may not equal, contain, or lie inside any of ``inputs`` (symlinks resolved); an
    existing ``out`` needs ``force``; a FIFO, a device or a socket is never replaced, even
    with ``force``; with ``suffixes``, the name must end in one of them (the format written:
    PNG bytes are never written to ``.pdf``). Returns ``out`` as a :class:`Path`.

    Raises:
        OutputError: with a message naming the path(s) and the fix.
    """
    from gaze_object_detector.core.errors import OutputError

    out = Path(out)
    if suffixes and out.suffix.lower() not in suffixes:
        names = ', '.join(suffixes[:-1]) + ' or ' + suffixes[-1] if len(suffixes) > 1 \
            else suffixes[0]
        raise OutputError(f'{what} {out}: the file must end in {names} (the format written)')
    refuse_special(out, what)
    real_out = _resolved(out)
    for source in inputs:
        real_in = _resolved(source)
        if real_out == real_in:
            raise OutputError(f'{what} {out} is the input {source}: choose another {what}')
        if real_in.is_relative_to(real_out):
            raise OutputError(f'{what} {out} contains the input {source}: writing it would '
                              f'destroy the input; choose another {what}')
        if real_out.is_relative_to(real_in):
            raise OutputError(f'{what} {out} lies inside the input {source}: choose a '
                              f'{what} outside it')
    if (out.exists() or out.is_symlink()) and not force:
        raise OutputError(f'{what} {out} already exists (use --force to replace it)')
    return out


def check_outputs(outputs: dict[str, tuple[Path | str | None, tuple[str, ...]]],
                  inputs: Iterable[Path | str] = (), force: bool = False) -> None:
    """:func:`check_output` for each of a verb's outputs, and no two of them the same file.

    ``outputs``: option name (``--out``) -> (path or None when not given, allowed suffixes).
    """
    from gaze_object_detector.core.errors import OutputError

    inputs = list(inputs)
    seen: dict[Path, str] = {}
    for option, (path, suffixes) in outputs.items():
        if path is None:
            continue
        check_output(path, inputs, force, option, suffixes)
        real = _resolved(path)
        if real in seen:
            raise OutputError(f'{option} {path} is also {seen[real]}: give each output its '
                              'own file')
        seen[real] = option


@contextlib.contextmanager
def atomic_files(paths: Iterable[Path | str], mode: str = 'wb') -> Iterator[list[IO[Any]]]:
    """Open :func:`atomic_file` temporaries for several outputs; all are renamed or none.

    A verb's outputs are written together or not at all: if writing any of them fails, every
    temporary is removed and no output is touched (the renames at the end follow one another
    with nothing in between that can fail but the rename itself).
    """
    with contextlib.ExitStack() as stack:
        handles = [stack.enter_context(atomic_file(p, mode)) for p in paths]
        yield handles


@contextlib.contextmanager
def output_handle(target: Path | str | IO[Any], mode: str = 'wb') -> Iterator[IO[Any]]:
    """Open a writer's output: ``target`` itself if it is an open file, else its atomic file.

    An open file comes from :func:`atomic_files` (several outputs written together).
    """
    if hasattr(target, 'write'):
        yield target   # type: ignore[misc]
        return
    with atomic_file(target, mode) as fh:   # type: ignore[arg-type]
        yield fh
