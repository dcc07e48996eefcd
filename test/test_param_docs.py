"""The parameter tables of the docs and config/detector.yaml agree with the nodes' descriptors.

The descriptors come from the real nodes (detector with the shipped bundle, both bridges)
started in private rclpy contexts; the checks also run on altered copies of the files, so
each kind of drift is shown to fail.
"""

from __future__ import annotations

from pathlib import Path
import shutil

from gaze_object_detector.ros import param_docs
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = ('docs/node.md', 'docs/bridges.md', 'config/detector.yaml')


@pytest.fixture(scope='module')
def tables() -> dict[str, list[param_docs.Param]]:
    return param_docs.node_parameters()


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    for name in FILES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def test_docs_and_yaml_agree_with_the_descriptors(tables):
    problems = param_docs.check(ROOT, tables=tables)
    assert not problems, '\n'.join(problems) + (
        '\nrun: .venv/bin/python -m gaze_object_detector.ros.param_docs --write')


def test_tables_hold_every_declared_parameter(tables):
    node = (ROOT / 'docs' / 'node.md').read_text()
    bridges = (ROOT / 'docs' / 'bridges.md').read_text()
    assert {'model_path', 'threshold', 'min_on_s', 'image_width', 'enabled'} <= {
        p.name for p in tables['detector']}
    assert {p.name for p in tables['bridges']} == {
        'frame_id', 'qos_depth', 'clock_period_s', 'clock_round_trips', 'reconnect_max_s'}
    assert {'host', 'topic'} <= {p.name for p in tables['pupil_core_bridge']}
    assert {'address', 'discover'} <= {p.name for p in tables['neon_bridge']}
    for p in tables['detector']:
        assert f'| `{p.name}` |' in node
    for key in ('bridges', 'pupil_core_bridge', 'neon_bridge'):
        for p in tables[key]:
            assert f'| `{p.name}` |' in bridges
    ranges = {p.name: p.limits for p in tables['detector']}
    assert ranges['min_fill'] == '0..1' and ranges['reset_gap_s'] == '0..3600'


def test_a_stale_table_fails_and_write_restores_it(tables, tree):
    page = tree / 'docs' / 'node.md'
    page.write_text(page.read_text().replace('| `min_fill` | double | `1.0` |',
                                             '| `min_fill` | double | `0.5` |'))
    assert param_docs.check(tree, tables=tables) == [
        'docs/node.md: a parameter table differs from the descriptors']
    assert param_docs.check(tree, write=True, tables=tables) == []
    assert page.read_text() == (ROOT / 'docs' / 'node.md').read_text()


def test_a_missing_table_fails(tables, tree):
    page = tree / 'docs' / 'bridges.md'
    page.write_text(page.read_text().replace('<!-- parameters: neon_bridge', '<!-- neon'))
    assert "docs/bridges.md: no table 'neon_bridge' between markers" in param_docs.check(
        tree, tables=tables)


@pytest.mark.parametrize('old, new, problem', [
    ('    min_fill: 1.0\n', '', 'declared parameter min_fill is missing'),
    ('    enabled: true\n', '    enabled: true\n    enable: true\n',
     'enable is not a declared parameter'),
    ('    # min_on_s: 0.0\n', '', 'declared parameter min_on_s is missing'),
    ('    eval_rate_hz: 0.0\n', '    eval_rate_hz: 30.0\n',
     'eval_rate_hz: 30.0 but the default is 0.0'),
    ('    expected_rate_hz: 200.0\n', '    expected_rate_hz: 200\n',
     'expected_rate_hz: 200 but the default is 200.0'),
    ('    # image_width: 1088\n', '    image_width: 1088\n    # image_width: 1088\n',
     'image_width is given and commented out'),
])
def test_yaml_drift_fails(tables, tree, old, new, problem):
    config = tree / 'config' / 'detector.yaml'
    text = config.read_text()
    assert old in text
    config.write_text(text.replace(old, new))
    assert param_docs.check(tree, tables=tables) == [f'detector.yaml: {problem}']


def test_the_command_checks_and_exits_1_on_drift(tree, capsys):
    assert param_docs.main(['--root', str(ROOT)]) == 0
    config = tree / 'config' / 'detector.yaml'
    config.write_text(config.read_text().replace('    min_fill: 1.0\n', ''))
    assert param_docs.main(['--root', str(tree)]) == 1
    assert 'error: detector.yaml: declared parameter min_fill is missing' in (
        capsys.readouterr().err)
