"""The parameter tables of the docs, written from the nodes' own descriptors (one source).

Each node is started in a private :class:`rclpy.Context` (the detector with the shipped
default bundle; the bridges with a reader that never connects) and asked for its parameters:
name, type, default, range, read-only flag and description, as ``ros2 param describe`` shows
them. Nothing here repeats a parameter. The tables go between marker comments in
``docs/node.md`` and ``docs/bridges.md``; ``config/detector.yaml`` is checked against the
same descriptors (every declared parameter once, at its default)::

    python -m gaze_object_detector.ros.param_docs --write    # rewrite the tables
    python -m gaze_object_detector.ros.param_docs            # exit 1 if anything disagrees
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import dataclasses
from pathlib import Path
import re
import sys
import time

from gaze_object_detector.ros.bridges.base import BridgeError, BridgeNode
from gaze_object_detector.ros.bridges.neon import NeonBridge
from gaze_object_detector.ros.bridges.pupil_core import PupilCoreBridge
from gaze_object_detector.ros.detector_node import GazeObjectDetector
from gaze_object_detector.ros.harness import default_domain_id, localhost_by_default
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
import rclpy
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[2]
#: Declared by rclpy itself for every node (not ours to document).
BUILTIN = ('use_sim_time', 'start_type_description_service')
_TYPES = {ParameterType.PARAMETER_BOOL: 'bool', ParameterType.PARAMETER_INTEGER: 'int',
          ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string'}
#: Which tables live in which page.
PAGES = {'docs/node.md': ('detector',),
         'docs/bridges.md': ('bridges', 'pupil_core_bridge', 'neon_bridge')}
_BLOCK = re.compile(r'(<!-- parameters: (?P<key>\w+) [^>]*-->\n)(?P<body>.*?)'
                    r'(<!-- end parameters -->)', re.S)
#: A commented-out key in a parameter file: ``    # image_width: 1088`` (one value, no more).
_COMMENTED = re.compile(r'^\s+#\s?(?P<name>[a-z][a-z0-9_]*): (?P<value>\S+)$')


@dataclasses.dataclass(frozen=True)
class Param:
    """One declared parameter, as the node's descriptor states it."""

    name: str
    kind: str
    default: object
    limits: str
    read_only: bool
    description: str


def _range(d: ParameterDescriptor) -> str:
    for r in (*d.integer_range, *d.floating_point_range):
        return f'{r.from_value:g}..{r.to_value:g}'
    return ''


#: rclpy's standard QoS override parameters (``qos_overrides./gaze.subscription.*``): rclpy
#: declares and documents them; docs/node.md says how to set them.
QOS_OVERRIDES = 'qos_overrides.'


def describe(factory: Callable[[rclpy.Context], Node]) -> list[Param]:
    """Start the node ``factory(context)`` in a private context; return its parameters."""
    localhost_by_default()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=default_domain_id(),
               args=['--ros-args', '--log-level', 'warn'])
    try:
        node = factory(context)
        try:
            names = [n for n in node.list_parameters([], 0).names
                     if n not in BUILTIN and not n.startswith(QOS_OVERRIDES)]
            return [Param(n, _TYPES[d.type], node.get_parameter(n).value, _range(d),
                          d.read_only, d.description)
                    for n, d in zip(names, node.describe_parameters(names))]
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _quiet(cls: type[BridgeNode]) -> Callable[[rclpy.Context], Node]:
    """Make a bridge of ``cls`` whose reader never connects and whose checks never stop it.

    A bridge declares all its parameters before it checks them or its client library, so a
    refused check (``address`` empty, no library) still leaves every parameter declared.
    """
    def declare_tracker(self: BridgeNode) -> None:
        try:
            cls.declare_tracker(self)
        except BridgeError:
            pass

    def run_reader(self: BridgeNode) -> None:
        while not self.stopping:
            time.sleep(0.01)

    quiet = type(f'Quiet{cls.__name__}', (cls,), {'declare_tracker': declare_tracker,
                                                  'run_reader': run_reader})
    return lambda context: quiet(context=context)


def node_parameters() -> dict[str, list[Param]]:
    """Every node's parameters; a bridge's table lists only what the base does not declare."""
    common = describe(_quiet(BridgeNode))
    shared = {p.name for p in common}
    tables = {'detector': describe(lambda context: GazeObjectDetector(context=context)),
              'bridges': common}
    for key, cls in (('pupil_core_bridge', PupilCoreBridge), ('neon_bridge', NeonBridge)):
        tables[key] = [p for p in describe(_quiet(cls)) if p.name not in shared]
    return tables


def _value(value: object) -> str:
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    if isinstance(value, str):
        return f"`'{value}'`"
    return f'`{value!r}`'


def table(params: list[Param]) -> str:
    """Return the markdown table of ``params``."""
    rows = ['| parameter | type | default | range | run-time | description |',
            '|---|---|---|---|---|---|']
    rows += [f'| `{p.name}` | {p.kind} | {_value(p.default)} | {p.limits} | '
             f'{"read-only" if p.read_only else "yes"} | {p.description} |' for p in params]
    return '\n'.join(rows) + '\n'


def render(text: str, tables: dict[str, list[Param]], where: str) -> str:
    """``text`` with every marked block replaced by its table.

    Raises:
        KeyError: A block names no known table (the message names the page).
    """
    def block(match: re.Match[str]) -> str:
        key = match['key']
        if key not in tables:
            raise KeyError(f'{where}: no parameter table {key!r} (known: {sorted(tables)})')
        return match.group(1) + table(tables[key]) + match.group(4)

    return _BLOCK.sub(block, text)


def yaml_problems(path: Path, params: list[Param], node: str) -> list[str]:
    """Where the parameter file ``path`` disagrees with the declared ``params``.

    Every declared parameter appears once, as a key or, where setting it would override a
    default taken from the bundle, as a commented-out key (``# image_width: 1088``); every
    value equals the declared default and has its type (``1.0``, not ``1``, for a double).
    """
    import yaml

    text = path.read_text(encoding='utf-8')
    keys = yaml.safe_load(text)[f'/**/{node}']['ros__parameters']
    commented = {m['name']: yaml.safe_load(m['value'])
                 for m in map(_COMMENTED.match, text.splitlines()) if m}
    declared = {p.name: p.default for p in params}
    problems = [f'{path.name}: {n} is not a declared parameter' for n in
                sorted(set(keys) | set(commented)) if n not in declared]
    problems += [f'{path.name}: {n} is given and commented out' for n in
                 sorted(set(keys) & set(commented))]
    for name, default in declared.items():
        if name not in keys and name not in commented:
            problems.append(f'{path.name}: declared parameter {name} is missing')
            continue
        value = keys[name] if name in keys else commented[name]
        if type(value) is not type(default) or value != default:
            problems.append(f'{path.name}: {name}: {value!r} but the default is {default!r}')
    return problems


def check(root: Path = ROOT, write: bool = False,
          tables: dict[str, list[Param]] | None = None) -> list[str]:
    """Compare (or with ``write`` rewrite) the docs' tables; check config/detector.yaml.

    ``tables``: the parameters (default: :func:`node_parameters`, which starts the nodes).
    """
    tables = tables or node_parameters()
    problems = []
    for page in PAGES:
        path = root / page
        text = path.read_text(encoding='utf-8')
        found = {m['key'] for m in _BLOCK.finditer(text)}
        problems += [f'{page}: no table {k!r} between markers' for k in PAGES[page]
                     if k not in found]
        new = render(text, tables, page)
        if new != text and write:
            path.write_text(new, encoding='utf-8')
        elif new != text:
            problems.append(f'{page}: a parameter table differs from the descriptors')
    problems += yaml_problems(root / 'config' / 'detector.yaml', tables['detector'],
                              'gaze_object_detector')
    return problems


def main(argv: list[str] | None = None) -> int:
    """Check (exit 1 with one line per problem) or ``--write`` the parameter tables."""
    parser = argparse.ArgumentParser(prog='python -m gaze_object_detector.ros.param_docs',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--write', action='store_true', help='rewrite the tables in docs/')
    parser.add_argument('--root', type=Path, default=ROOT, help='the source tree')
    args = parser.parse_args(argv)
    problems = check(args.root, args.write)
    for problem in problems:
        print(f'error: {problem}', file=sys.stderr)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
