"""The file-system side of bags: inputs that must be regular files, outputs to undo.

Inputs: ``metadata.yaml`` and the data files it lists must be regular files
(:func:`check_regular`): a FIFO would block the reader for ever, and a symlink loop or a
broken link deserves its own message, not "file not found".

Outputs:
A conversion is all or nothing (:class:`Staging`): each bag (or recording) is written into
``.<recording_id>.<random>.bag.tmp`` beside its target (the :mod:`gaze_object_detector._fs`
naming), and all are renamed into place together once every one is complete. A failed run
removes its temporaries and the output folders it created, so the output is as it was and
a re-run needs no ``--force``; a killed run leaves temporaries behind, which the next
conversion of the same recording removes with a warning.
"""

from __future__ import annotations

from collections.abc import Sequence
import errno
import glob
import logging
import os
from pathlib import Path, PurePath
import stat
import tempfile
from types import TracebackType
from typing import Any

from gaze_object_detector._fs import (make_parents, remove_if_empty, remove_paths,
                                      replace_folder, stale_temporaries,
                                      TMP_SUFFIX as _FS_SUFFIX)
from gaze_object_detector.core.errors import BagError

TMP_KIND = 'bag'
TMP_SUFFIX = f'.{TMP_KIND}{_FS_SUFFIX}'
_log = logging.getLogger(__name__)


def remove_stale(out: Path, recording_id: str) -> list[Path]:
    """Remove the temporaries of ``recording_id`` a killed bag writer left in ``out``; warn.

    Both names: ``.<id>.<random>.bag.tmp`` and the older ``.<id>.<random>.partial``.
    """
    stale = stale_temporaries(out, TMP_KIND, recording_id)
    if out.is_dir():
        stale += sorted(out.glob(f'{glob.escape(f".{recording_id}.")}*.partial'))
    for path in remove_paths(stale):
        _log.warning('warning: removed %s, left by an interrupted earlier conversion', path)
    return stale


class Staging:
    """The outputs of one conversion run, moved into ``out`` together or not at all.

    ``with Staging(out) as staging:`` then, per output, ``tmp = staging.folder(name)``,
    write ``tmp/<name>``, ``staging.add(tmp / name, out / name)``. On a clean exit every
    added folder replaces its target; on an exception nothing in ``out`` changes (the
    temporaries and the folders created for ``out`` are removed).
    """

    def __init__(self, out: Path, kind: str = TMP_KIND) -> None:
        """Prepare to stage outputs for the folder ``out``."""
        self.out = out
        self.kind = kind
        self._created: list[Path] = []
        self._temporaries: list[Path] = []
        self._moves: list[tuple[Path, Path]] = []

    def __enter__(self) -> Staging:
        """Create ``out`` (and its missing parents)."""
        try:
            self._created = make_parents(self.out)
        except OSError as err:
            raise BagError(f'{self.out}: cannot create the output folder: '
                           f'{err.strerror}') from err
        return self

    def folder(self, name: str) -> Path:
        """Return a new hidden temporary folder for the output ``name``."""
        try:
            suffix = f'.{self.kind}{_FS_SUFFIX}'
            tmp = Path(tempfile.mkdtemp(prefix=f'.{name}.', suffix=suffix, dir=self.out))
        except OSError as err:
            raise BagError(f'{self.out}: cannot create a folder there: {err.strerror}') \
                from err
        self._temporaries.append(tmp)
        return tmp

    def add(self, new: Path, target: Path) -> None:
        """Move the complete folder ``new`` to ``target`` when the run succeeds."""
        self._moves.append((new, target))

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Commit on success; on failure leave ``out`` as it was."""
        try:
            if kind is None:
                for new, target in self._moves:
                    try:
                        replace_folder(new, target)
                    except OSError as os_err:
                        raise BagError(f'{target}: cannot move the written output into '
                                       f'place: {os_err.strerror}') from os_err
        finally:
            remove_paths(self._temporaries)
            if kind is not None:
                remove_if_empty(self._created)


_KINDS = ((stat.S_ISFIFO, 'a FIFO (named pipe)'), (stat.S_ISDIR, 'a folder'),
          (stat.S_ISSOCK, 'a socket'), (stat.S_ISCHR, 'a character device'),
          (stat.S_ISBLK, 'a block device'))


def check_regular(path: Path, what: str) -> None:
    """Raise a BagError unless ``path`` is (a symlink to) a regular file; say what it is."""
    try:
        mode = os.stat(path).st_mode
    except OSError as err:
        if err.errno == errno.ELOOP:
            problem = 'is a symbolic link loop'
        elif err.errno == errno.ENOENT:
            problem = ('is a broken symbolic link' if os.path.islink(path)
                       else 'does not exist')
        else:
            problem = f'cannot be read: {err.strerror}'
        raise BagError(f'{path}: {what} {problem}') from err
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), 'not a file')
        raise BagError(f'{path}: {what} is {kind}, not a regular file (reading it could '
                       'block for ever)')


def listed_data_files(bag: Path) -> list[Path]:
    """Return the data files the bag's ``metadata.yaml`` lists (as rosbags opens them).

    [] when unsure.

    A ``metadata.yaml`` that does not parse is left to rosbags, which names the problem.
    """
    from ruamel.yaml import YAML, YAMLError

    try:
        info = YAML(typ='safe').load((bag / 'metadata.yaml').read_text(encoding='utf-8'))
        names = info['rosbag2_bagfile_information']['relative_file_paths']
    except (OSError, YAMLError, UnicodeDecodeError, KeyError, TypeError, ValueError):
        return []
    if not isinstance(names, list):
        return []
    return [bag / PurePath(name).name for name in names if isinstance(name, str)]


def error_name(err: BaseException) -> str:
    """``struct.error`` rather than ``error``; builtins and rosbags' errors by their name."""
    cls = type(err)
    return f'{cls.__module__}.{cls.__name__}' if cls.__name__ == 'error' else cls.__name__


def check_counts(path: Path, counts: dict[str, int], connections: Sequence[Any]) -> None:
    """Raise a BagError when a full read found other message counts than metadata.yaml states.

    A damaged mcap summary can make rosbags skip chunks without an error; this catches it.
    """
    for topic, n in counts.items():
        expected = sum(c.msgcount for c in connections if c.topic == topic)
        if n != expected:
            raise BagError(f'{path}: the bag data is damaged: reading it gave {n} {topic} '
                           f'message(s), its metadata.yaml counts {expected}')
