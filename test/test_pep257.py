"""The ament pep257 docstring check, with the Google convention the package follows."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Check docstrings: strict Google convention in the package, relaxed in tests."""
    rc_package = main(argv=['--convention', 'google', 'gaze_object_detector', 'setup.py'])
    rc_tests = main(argv=['--ignore', 'D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106',
                          'D107', 'D203', 'D213', 'D406', 'D407', 'D413', '--', 'test'])
    assert rc_package == 0 and rc_tests == 0, 'Found code style errors / warnings'
