"""The launch files, run against recording stand-ins of ``launch`` (not installed here).

``launch`` and ``launch_ros`` come with ``ros2 launch`` on a robot, not as wheels. Each file
(and :mod:`gaze_object_detector.ros.launch_parts`, which they share) is run with stand-ins
that record every constructor call (class name, positional and keyword arguments), so the
tests read the description ``ros2 launch`` would build. Each ``Node(...)`` must name an
executable that setup.py installs, and every parameter it sets must be one that the node's
module declares; both bridge launch files must give the bridge (where it has them) and the
detector the same image size arguments. Every launch file declares ``use_sim_time`` and
passes it to every node it starts.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path
import py_compile
import sys
import types

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'gaze_object_detector'
#: Executable -> the modules whose declare calls define its parameters.
MODULES = {
    'pupil_core_bridge': ['ros/bridges/pupil_core.py', 'ros/bridges/base.py'],
    'neon_bridge': ['ros/bridges/neon.py', 'ros/bridges/base.py'],
    'detector': ['ros/detector_node.py'],
    'scene_overlay': ['ros/overlay_node.py'],
}
for _bridge in ('pupil_core_bridge', 'neon_bridge'):   # the scene video parameters
    MODULES[_bridge].append('ros/scene_video.py')
#: Parameters every rclpy node declares itself.
BUILTIN = {'use_sim_time'}
#: The classes of launch / launch_ros the launch files use, by module.
LAUNCH_API = {'launch': ['LaunchDescription'], 'launch.actions': ['DeclareLaunchArgument'],
              'launch.conditions': ['IfCondition'],
              'launch.substitutions': ['LaunchConfiguration', 'PythonExpression'],
              'launch_ros': [], 'launch_ros.actions': ['Node'],
              'launch_ros.parameter_descriptions': ['ParameterValue']}


class Call:
    """One recorded constructor call; ``repr`` is the call as written in the launch file."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs

    def __repr__(self):
        def text(value):
            return value.__name__ if isinstance(value, type) else repr(value)
        parts = [text(a) for a in self.args] + [f'{k}={text(v)}' for k, v in self.kwargs.items()]
        return f'{type(self).__name__}({", ".join(parts)})'


def describe(path: Path, monkeypatch) -> list[Call]:
    """Run ``path``'s ``generate_launch_description()``; return its recorded actions."""
    for name, classes in LAUNCH_API.items():
        module = types.ModuleType(name)
        for cls in classes:
            setattr(module, cls, type(cls, (Call,), {}))
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.delitem(sys.modules, 'gaze_object_detector.ros.launch_parts', raising=False)
    import ament_index_python.packages as ament
    monkeypatch.setattr(ament, 'get_package_share_directory', lambda pkg: f'/share/{pkg}')
    spec = importlib.util.spec_from_file_location(f'launch_file_{path.stem}', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    monkeypatch.delitem(sys.modules, 'gaze_object_detector.ros.launch_parts', raising=False)
    assert type(description).__name__ == 'LaunchDescription'
    return list(description.args[0])


def of_kind(actions: list[Call], kind: str) -> list[Call]:
    return [a for a in actions if type(a).__name__ == kind]


def declared_parameters(paths: list[str]) -> set[str]:
    """Collect the first string argument of every ``declare``-like call in the modules."""
    names = set()
    for rel in paths:
        for node in ast.walk(ast.parse((PKG / rel).read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr in ('declare', '_declare', 'declare_parameter') and \
                    node.args and isinstance(node.args[0], ast.Constant):
                names.add(node.args[0].value)
    return names


def console_scripts() -> set[str]:
    """Collect the console script names from setup.py's entry_points."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return {elt.value.split('=')[0].strip() for elt in value.elts}
    raise AssertionError('setup.py has no console_scripts')


def launched_nodes(path: Path, monkeypatch) -> list[tuple[str, dict[str, Call]]]:
    """Return (executable, {parameter: value}) for every Node of a launch file."""
    nodes = []
    for node in of_kind(describe(path, monkeypatch), 'Node'):
        params: dict[str, Call] = {}
        for item in node.kwargs.get('parameters', []):
            if repr(item) == "LaunchConfiguration('params_file')":
                continue   # a parameters file (checked by test_config)
            assert isinstance(item, dict), 'parameters must be dicts'
            params.update(item)
        nodes.append((node.kwargs['executable'], params))
    return nodes


@pytest.mark.parametrize('name,bridge', [('pupil_core.launch.py', 'pupil_core_bridge'),
                                         ('neon.launch.py', 'neon_bridge')])
def test_launch_file_names_real_executables_and_parameters(name: str, bridge: str,
                                                           monkeypatch) -> None:
    path = ROOT / 'launch' / name
    py_compile.compile(str(path), doraise=True)
    nodes = dict(launched_nodes(path, monkeypatch))
    assert set(nodes) == {bridge, 'detector', 'scene_overlay'}
    scripts = console_scripts()
    for executable, params in nodes.items():
        assert executable in scripts, f'{executable} is not installed by setup.py'
        unknown = set(params) - declared_parameters(MODULES[executable]) - BUILTIN
        assert not unknown, f'{name}: {executable} does not declare {sorted(unknown)}'
    detector = nodes['detector']
    assert {'image_width', 'image_height'} <= set(detector)
    if 'image_width' in nodes[bridge]:   # the same launch argument on both nodes
        for key in ('image_width', 'image_height'):
            assert repr(nodes[bridge][key]) == repr(detector[key]) == \
                f"ParameterValue(LaunchConfiguration('{key}'), value_type=int)"


def test_declared_parameters_are_found() -> None:
    """The ast reading finds the parameters the issue names (it cannot pass vacuously)."""
    assert {'host', 'port', 'min_confidence', 'image_width', 'image_height',
            'frame_id'} <= declared_parameters(MODULES['pupil_core_bridge'])
    assert {'address', 'port', 'discover', 'publish_scene_video',
            'frame_id'} <= declared_parameters(MODULES['neon_bridge'])
    assert {'model_path', 'image_width', 'image_height'} <= \
        declared_parameters(MODULES['detector'])


LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))


def launch_arguments(path: Path, monkeypatch) -> dict[str, dict[str, object]]:
    """{name: {keyword: value}} of the launch file's DeclareLaunchArgument actions."""
    return {a.args[0]: a.kwargs
            for a in of_kind(describe(path, monkeypatch), 'DeclareLaunchArgument')}


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_launch_file_passes_use_sim_time_to_every_node(path: Path, monkeypatch) -> None:
    """``use_sim_time:=true`` is a declared argument and reaches every node as a bool."""
    assert 'use_sim_time' in launch_arguments(path, monkeypatch)
    nodes = launched_nodes(path, monkeypatch)
    assert nodes
    for executable, params in nodes:
        assert 'use_sim_time' in params, f'{path.name}: {executable} does not get use_sim_time'
        assert repr(params['use_sim_time']) == \
            "ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)"


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_every_launch_argument_has_a_description_and_is_used(path: Path, monkeypatch) -> None:
    """``--show-args`` never prints "no description given"; no argument is ignored."""
    arguments = launch_arguments(path, monkeypatch)
    assert len(arguments) >= 4, path.name   # the reading finds them
    used = repr(of_kind(describe(path, monkeypatch), 'Node'))
    for name, keywords in arguments.items():
        description = keywords.get('description')
        assert isinstance(description, str) and description.strip(), \
            f'{path.name}: {name} has no description'
        assert f"LaunchConfiguration('{name}')" in used, f'{path.name}: {name} is unused'


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_the_shipped_bundle_choice_reaches_the_detector(path: Path, monkeypatch) -> None:
    """Where a launch file lets model_path '' pick the shipped bundle, model_dims picks too.

    ``model_dims:=2`` (Pupil Core's 2D gaze mapper, Neon) must reach the detector, not be
    silently ignored while the 3D bundle is loaded.
    """
    detector = dict(launched_nodes(path, monkeypatch)).get('detector')
    if detector is None or 'model_path' not in detector:
        pytest.skip(f'{path.name} passes a parameters file, not model_path')
    assert 'model_dims' in launch_arguments(path, monkeypatch), path.name
    assert repr(detector['model_dims']) == \
        "ParameterValue(LaunchConfiguration('model_dims'), value_type=int)"


def test_the_stand_ins_see_what_the_files_say(monkeypatch) -> None:
    """The recording reads real values: arguments, defaults, conditions, remappings."""
    actions = describe(ROOT / 'launch' / 'neon.launch.py', monkeypatch)
    arguments = {a.args[0]: a.kwargs for a in of_kind(actions, 'DeclareLaunchArgument')}
    assert arguments['model_dims']['default_value'] == '0'   # the camera's tracker: Neon 3D
    assert arguments['fallback_model_path']['default_value'] == ''
    assert arguments['image_width']['default_value'] == '1600'
    overlay = [n for n in of_kind(actions, 'Node') if n.kwargs['executable'] == 'scene_overlay']
    assert repr(overlay[0].kwargs['condition']) == "IfCondition(LaunchConfiguration('overlay'))"
    assert repr(overlay[0].kwargs['remappings']) == \
        "[('gaze', LaunchConfiguration('gaze_topic'))]"
