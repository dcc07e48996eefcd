"""Static type check of the pure (ROS-free) modules with mypy."""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PURE = ['errors', 'heatmap', 'recording', 'labels', 'dataset', 'simulate', 'models',
        'bundle', 'evaluation']


@pytest.mark.linter
def test_mypy_pure_modules():
    """Type-check every pure module that exists."""
    files = [str(ROOT / 'gaze_object_detector' / f'{m}.py') for m in PURE
             if (ROOT / 'gaze_object_detector' / f'{m}.py').exists()]
    proc = subprocess.run([sys.executable, '-m', 'mypy', '--ignore-missing-imports',
                           '--no-error-summary', '--cache-dir', '/tmp/.mypy_cache_god',
                           *files], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
