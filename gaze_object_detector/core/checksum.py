"""A bundle's SHA-256 sidecar ``<bundle>.sha256``: the file checks before anything is parsed.

The sidecar holds ``<64 hex digits>  <file name>`` (the ``sha256sum`` format); a bundle is
read only when its bytes match it. Every way a bundle path or its sidecar can be unusable
(missing, a directory, a broken or looping link, an empty or malformed sidecar) is one
:class:`~gaze_object_detector.core.errors.BundleError` naming the file. Stdlib only.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
import re

from gaze_object_detector.core.errors import BundleError

_DIGEST = re.compile(r'[0-9a-f]{64}')


def sha256_of(path: Path) -> str:
    """Return the hex SHA-256 of the file ``path``."""
    digest = hashlib.sha256()
    with open(path, 'rb') as fh:
        for block in iter(lambda: fh.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def sidecar_path(path: Path | str) -> Path:
    """Return the checksum file beside a bundle: ``<bundle>.sha256``."""
    path = Path(path)
    return path.with_name(path.name + '.sha256')


def check_file(path: Path) -> None:
    """Raise :class:`BundleError` unless ``path`` is a regular file (link targets count)."""
    if path.is_symlink() and not path.exists():
        raise BundleError(f'bundle {path}: a broken or looping symbolic link; give the bundle '
                          'file (.npz) or a link to it')
    if path.is_dir():
        raise BundleError(f'bundle {path}: is a directory; give the bundle file (.npz)')
    if not path.exists():
        raise BundleError(f'bundle not found: {path} (train one with `gaze-object-detector '
                          'train DATASET ... --out FILE.npz`, or use the shipped models/)')
    if not path.is_file():
        raise BundleError(f'bundle {path}: not a regular file')


def verify(path: Path | str) -> str:
    """Check the file against ``<path>.sha256``; return the digest.

    Raises:
        BundleError: the file or its checksum is missing or unreadable, the checksum file
            holds no digest, or they do not match.
    """
    path = Path(path)
    check_file(path)
    side = sidecar_path(path)
    hint = f'`gaze-object-detector bundle --write-checksum {path}`'
    if not side.is_file():
        if side.exists() or side.is_symlink():   # a FIFO, a device, a folder, a broken link
            raise BundleError(f'bundle {path}: checksum file {side} is not a regular file '
                              '(a FIFO, a device, a folder or a broken link); replace it by '
                              f'the checksum file, e.g. with {hint}')
        raise BundleError(f'bundle {path}: checksum file {side.name} is missing; if you trust '
                          f'the file, create it with {hint}')
    try:
        words = side.read_text(encoding='utf-8').split()
        actual = sha256_of(path)
    except (OSError, UnicodeDecodeError) as err:
        raise BundleError(f'bundle {path}: cannot read it or its checksum file {side.name}: '
                          f'{err}') from err
    expected = words[0].lower() if words else ''
    if not _DIGEST.fullmatch(expected):
        raise BundleError(f'bundle {path}: checksum file {side.name} holds no SHA-256 digest '
                          f'(expected "<64 hex digits>  {path.name}"); if you trust the file, '
                          f'write it again with {hint}')
    if actual != expected:
        raise BundleError(f'bundle {path}: SHA-256 mismatch (file {actual[:12]}..., '
                          f'{side.name} says {expected[:12]}...): the file is truncated or '
                          'altered; copy it again or retrain')
    return actual
