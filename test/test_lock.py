"""The lock (constraints.txt) holds every pin of requirements*.txt and all their dependencies.

requirements*.txt choose the versions; constraints.txt holds the whole dependency closure
still, so a fresh ``scripts/setup.sh`` installs what CI ran. Both directions are checked
against the packages installed in this environment.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
import re

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Installed by ``python -m venv`` itself, left out by ``pip freeze``.
VENV_OWN = {'pip', 'setuptools', 'wheel'}
PIN = re.compile(r'^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)$')


def pins(path: Path) -> dict[str, str]:
    """``name -> version`` of the ``name==version`` lines of ``path`` and the files it includes."""
    out: dict[str, str] = {}
    for raw in path.read_text().splitlines():
        line = raw.split('#', 1)[0].strip()
        if line.startswith('-r '):
            out.update(pins(path.parent / line[3:].strip()))
        elif line:
            m = PIN.match(line)
            assert m, f'{path.name}: "{raw}" is not a name==version pin'
            out[canonicalize_name(m.group(1))] = m.group(2)
    return out


LOCK = pins(ROOT / 'constraints.txt')
CHOSEN = {name: version for f in sorted(ROOT.glob('requirements*.txt'))
          for name, version in pins(f).items()}


def test_every_pin_of_the_requirements_is_locked_at_its_version() -> None:
    """A pin changed in requirements*.txt without a new lock fails here."""
    wrong = {n: (v, LOCK.get(n)) for n, v in CHOSEN.items() if LOCK.get(n) != v}
    assert not wrong, f'requirements pin -> lock: {wrong}'


def _installed(name: str) -> metadata.Distribution | None:
    try:
        return metadata.distribution(name)
    except metadata.PackageNotFoundError:
        return None


def test_the_dependency_closure_of_the_pins_is_locked() -> None:
    """Walk the installed metadata from every pin: each dependency reached is in the lock."""
    if _installed('pymovements') is None:
        pytest.skip('the test tools are not installed (scripts/setup.sh --test)')
    env = default_environment()
    todo, seen, missing = list(CHOSEN), set(), {}
    while todo:
        name = todo.pop()
        if name in seen or name in VENV_OWN:
            continue
        seen.add(name)
        dist = _installed(name)
        if dist is None:
            continue   # not installed here (another platform's marker, or not yet set up)
        if LOCK.get(name) != dist.version:
            missing[name] = (dist.version, LOCK.get(name))
        for spec in dist.requires or []:
            req = Requirement(spec)
            if req.marker is None or req.marker.evaluate({**env, 'extra': ''}):
                todo.append(canonicalize_name(req.name))
    assert not missing, f'installed version -> lock: {missing}'
    assert {'pandas', 'polars', 'pyarrow', 'threadpoolctl'} <= seen   # the walk goes deep


def test_setup_installs_with_the_lock() -> None:
    """scripts/setup.sh passes the lock to pip."""
    setup = (ROOT / 'scripts' / 'setup.sh').read_text()
    assert '-c constraints.txt' in setup
