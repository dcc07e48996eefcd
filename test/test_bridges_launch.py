"""The bridge launch files, read with ``ast`` (``launch`` is not installed here).

Each ``Node(...)`` must name an executable that setup.py installs, and every parameter it
sets must be one that the node's module declares; both launch files must give the bridge
(where it has them) and the detector the same image size arguments. Every launch file
declares ``use_sim_time`` and passes it to every node it starts (issue 10 item 13).
"""

from __future__ import annotations

import ast
from pathlib import Path
import py_compile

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


def launched_nodes(path: Path) -> list[tuple[str, dict[str, ast.AST]]]:
    """Return (executable, {parameter: value expression}) for every Node(...) call."""
    nodes = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'Node':
            kw = {k.arg: k.value for k in node.keywords}
            params: dict[str, ast.AST] = {}
            for item in getattr(kw.get('parameters'), 'elts', []):
                if ast.unparse(item) == "LaunchConfiguration('params_file')":
                    continue   # a parameters file (checked by test_config)
                assert isinstance(item, ast.Dict), 'parameters must be literal dicts'
                for key, value in zip(item.keys, item.values):
                    assert isinstance(key, ast.Constant), f'{path.name}: ** in parameters'
                    params[key.value] = value
            nodes.append((kw['executable'].value, params))
    return nodes


@pytest.mark.parametrize('name,bridge', [('pupil_core.launch.py', 'pupil_core_bridge'),
                                         ('neon.launch.py', 'neon_bridge')])
def test_launch_file_names_real_executables_and_parameters(name: str, bridge: str) -> None:
    path = ROOT / 'launch' / name
    py_compile.compile(str(path), doraise=True)
    nodes = dict(launched_nodes(path))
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
            assert ast.dump(nodes[bridge][key]) == ast.dump(detector[key])


def test_declared_parameters_are_found() -> None:
    """The ast reading finds the parameters the issue names (it cannot pass vacuously)."""
    assert {'host', 'port', 'min_confidence', 'image_width', 'image_height',
            'frame_id'} <= declared_parameters(MODULES['pupil_core_bridge'])
    assert {'address', 'port', 'discover', 'publish_scene_video',
            'frame_id'} <= declared_parameters(MODULES['neon_bridge'])
    assert {'model_path', 'image_width', 'image_height'} <= \
        declared_parameters(MODULES['detector'])


def declared_launch_arguments(path: Path) -> set[str]:
    """Names of the DeclareLaunchArgument(...) calls of a launch file."""
    return {node.args[0].value for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call) and getattr(node.func, 'id', None) ==
            'DeclareLaunchArgument' and node.args and isinstance(node.args[0], ast.Constant)}


@pytest.mark.parametrize('name', ['detector.launch.py', 'pupil_core.launch.py',
                                  'neon.launch.py'])
def test_launch_file_passes_use_sim_time_to_every_node(name: str) -> None:
    """``use_sim_time:=true`` is a declared argument and reaches every node as a bool."""
    path = ROOT / 'launch' / name
    assert 'use_sim_time' in declared_launch_arguments(path)
    tree = ast.parse(path.read_text())
    names = {target.id: ast.unparse(node.value) for node in ast.walk(tree)
             if isinstance(node, ast.Assign) for target in node.targets
             if isinstance(target, ast.Name)}
    nodes = launched_nodes(path)
    assert nodes
    for executable, params in nodes:
        assert 'use_sim_time' in params, f'{name}: {executable} does not get use_sim_time'
        text = ast.unparse(params['use_sim_time'])
        text = names.get(text, text)
        assert text == "ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)"


LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))


def launch_arguments(path: Path) -> dict[str, dict[str, ast.AST]]:
    """{name: {keyword: value expression}} of the DeclareLaunchArgument(...) calls."""
    return {node.args[0].value: {k.arg: k.value for k in node.keywords}
            for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call) and getattr(node.func, 'id', None) ==
            'DeclareLaunchArgument' and node.args and isinstance(node.args[0], ast.Constant)}


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_every_launch_argument_has_a_description_and_is_used(path: Path) -> None:
    """``--show-args`` never prints "no description given"; no argument is ignored."""
    arguments = launch_arguments(path)
    assert len(arguments) >= 4, path.name   # the reading finds them
    text = path.read_text()
    for name, keywords in arguments.items():
        description = keywords.get('description')
        assert description is not None, f'{path.name}: {name} has no description'
        if isinstance(description, ast.Constant):
            assert str(description.value).strip(), f'{path.name}: {name}: empty description'
        assert f"LaunchConfiguration('{name}')" in text, f'{path.name}: {name} is unused'


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_the_shipped_bundle_choice_reaches_the_detector(path: Path) -> None:
    """Where a launch file lets model_path '' pick the shipped bundle, model_dims picks too.

    ``model_dims:=2`` (Pupil Core's 2D gaze mapper, Neon) must reach the detector, not be
    silently ignored while the 3D bundle is loaded.
    """
    detector = dict(launched_nodes(path)).get('detector')
    if detector is None or 'model_path' not in detector:
        pytest.skip(f'{path.name} passes a parameters file, not model_path')
    assert 'model_dims' in launch_arguments(path), path.name
    assert ast.unparse(detector['model_dims']) == \
        "ParameterValue(LaunchConfiguration('model_dims'), value_type=int)"
