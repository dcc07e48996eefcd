"""Static type check of the pure (ROS-free) modules with mypy; core/ under its strict flags.

The flags live in setup.cfg ([mypy] sections). mypy is a test tool (requirements-test.txt):
where it is missing the check is skipped, except in CI (``CI=true``), where it must run.
"""

import configparser
import importlib.util
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile

from gaze_object_detector.learning import registry
import pytest

ROOT = Path(__file__).resolve().parents[1]
PURE = ['core', 'data', 'learning', 'bags']
CORE = 'mypy-gaze_object_detector.core.*'


def _need_mypy():
    if importlib.util.find_spec('mypy') is None:
        if os.environ.get('CI', '').lower() == 'true':
            pytest.fail('mypy is not installed, and CI must run the type check '
                        '(bash scripts/setup.sh --test installs it)')
        pytest.skip('mypy is not installed (bash scripts/setup.sh --test installs it)')


def _mypy(*args):
    cache = Path(tempfile.gettempdir()) / 'gaze_object_detector_mypy_cache'
    return subprocess.run([sys.executable, '-m', 'mypy', '--cache-dir', str(cache), *args],
                          capture_output=True, text=True, cwd=ROOT)


@pytest.mark.linter
def test_mypy_pure_modules():
    """Type-check every ROS-free layer with the flags of setup.cfg (core/ strict)."""
    _need_mypy()
    files = [str(ROOT / 'gaze_object_detector' / m) for m in PURE]
    proc = _mypy('--no-error-summary', *files)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.linter
def test_core_section_turns_on_every_strict_flag():
    """setup.cfg's core section spells out every flag this mypy's --strict enables."""
    _need_mypy()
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
def test_method_modules_meet_their_protocol_statically(tmp_path):
    """Every module of the method registry, assigned to a ``MethodModule``, type-checks."""
    _need_mypy()
    lines = ['from gaze_object_detector.learning.registry import MethodModule']
    for name, (_roles, module) in registry.METHODS.items():
        lines += [f'from gaze_object_detector.learning.methods import {module} as m_{name}',
                  f'c_{name}: MethodModule = m_{name}']
    check = tmp_path / 'method_contracts.py'
    check.write_text('\n'.join(lines) + '\n')
    proc = _mypy('--no-error-summary', str(check))
    assert proc.returncode == 0, proc.stdout + proc.stderr
