"""Dead code: vulture over the package and everything that uses it, against an allow-list.

vulture (requirements-test.txt) reads the package with ``scripts/``, ``experiments/``,
``launch/`` and ``test/``, so a name used only there counts as used. ``vulture_allowlist.py``
names what vulture cannot see being used (console-script strings, ROS callbacks, library
hooks), each with its reason. Where vulture is missing the check is skipped, except in CI
(``CI=true``), where it must run.
"""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The code vulture reads; test/ holds vulture_allowlist.py.
PATHS = ['gaze_object_detector', 'scripts', 'experiments', 'launch', 'test', 'setup.py']


@pytest.mark.linter
def test_vulture_finds_no_dead_code(require_tool):
    """Every function, class, variable and attribute is used somewhere, or allow-listed."""
    require_tool('vulture', 'the dead-code check')
    proc = subprocess.run([sys.executable, '-m', 'vulture', *PATHS], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 0 and not proc.stdout, \
        'vulture found unused code (delete it, or allow-list it with its reason in ' \
        f'test/vulture_allowlist.py):\n{proc.stdout}{proc.stderr}'
