"""Static type check of the whole package with mypy; core/ under its strict flags.

The flags live in setup.cfg ([mypy] sections). mypy is a test tool (requirements-test.txt):
where it is missing the check is skipped, except in CI (``CI=true``), where it must run.
"""

import configparser
from pathlib import Path
import re
import subprocess
import sys
import tempfile

import gaze_object_detector
from gaze_object_detector.learning import registry
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Every layer of the package is typed: the ROS-free ones and ros/, render/, bench/, cli/.
TYPED = ['core', 'data', 'learning', 'bags', 'render', 'ros', 'bench', 'cli', 'resources.py',
         '_fs.py', '__init__.py']
CORE = 'mypy-gaze_object_detector.core.*'


def _mypy(*args):
    cache = Path(tempfile.gettempdir()) / 'gaze_object_detector_mypy_cache'
    return subprocess.run([sys.executable, '-m', 'mypy', '--cache-dir', str(cache), *args],
                          capture_output=True, text=True, cwd=ROOT)


@pytest.mark.linter
def test_mypy_package(require_tool):
    """Type-check every layer with the flags of setup.cfg (core/ strict)."""
    require_tool('mypy', 'the type check')
    files = [str(ROOT / 'gaze_object_detector' / m) for m in TYPED]
    proc = _mypy('--no-error-summary', *files)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_every_module_is_typed():
    """TYPED covers the package: a new top-level module or layer is type-checked too."""
    package = Path(gaze_object_detector.__file__).parent
    present = {p.name for p in package.iterdir()
               if (p.is_dir() and (p / '__init__.py').exists()) or p.suffix == '.py'}
    assert present == set(TYPED), f'not type-checked: {sorted(present - set(TYPED))}'


@pytest.mark.linter
def test_core_section_turns_on_every_strict_flag(require_tool):
    """setup.cfg's core section spells out every flag this mypy's --strict enables."""
    require_tool('mypy', 'the type check')
    text = re.sub(r'-\s+', '-', ' '.join(_mypy('--help').stdout.split()))
    found = re.search(r'--strict Strict mode; enables the following flags: '
                      r'((?:--[\w-]+, )*--[\w-]+)', text)
    assert found, 'mypy --help no longer lists the flags of --strict'
    flags = [f.strip() for f in found.group(1).split(',')]
    config = configparser.ConfigParser()
    config.read(ROOT / 'setup.cfg')
    section = dict(config['mypy']) | dict(config[CORE])
    missing = []
    for flag in flags:
        name = flag.lstrip('-').replace('-', '_')
        want = 'True'
        if name.startswith('no_'):
            name, want = name[3:], 'False'
        if section.get(name) != want:
            missing.append(f'{name} = {want}')
    assert not missing, f'setup.cfg [{CORE}] lacks {missing} (flags of mypy --strict)'


@pytest.mark.linter
def test_method_modules_meet_their_protocol_statically(tmp_path, require_tool):
    """Every module of the method registry, assigned to a ``MethodModule``, type-checks."""
    require_tool('mypy', 'the type check')
    lines = ['from gaze_object_detector.learning.registry import MethodModule']
    for name, (_roles, module) in registry.METHODS.items():
        lines += [f'from gaze_object_detector.learning.methods import {module} as m_{name}',
                  f'c_{name}: MethodModule = m_{name}']
    check = tmp_path / 'method_contracts.py'
    check.write_text('\n'.join(lines) + '\n')
    proc = _mypy('--no-error-summary', str(check))
    assert proc.returncode == 0, proc.stdout + proc.stderr
