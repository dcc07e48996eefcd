"""The layers of docs/architecture.md, checked from the source.

import-linter states the layers and the absence of import circles as contracts
(``.importlinter``); what it cannot state is checked here: ``core/`` imports only NumPy and
the standard library, no module reaches into another's private names, and the size of
modules and functions. Every ``import`` counts, also those inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys
import warnings

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'gaze_object_detector'
NAME = 'gaze_object_detector'
#: A module past this many lines gets a warning (a review signal: find its second idea).
WARN_MODULE_LINES = 400
#: A module past this many lines fails the suite.
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 60


def _modules() -> dict[str, Path]:
    mods = {}
    for path in sorted(PKG.rglob('*.py')):
        rel = path.relative_to(PKG.parent).with_suffix('')
        parts = list(rel.parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        mods['.'.join(parts)] = path
    return mods


MODULES = _modules()


def _imports(path: Path, module: str) -> list[str]:
    """Every module name ``path`` imports (absolute, resolved against ``module``)."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')
                anchor = anchor[:len(anchor) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            # ``from pkg import module`` depends on the module; the package's own
            # ``__init__`` runs for every submodule import, so it is not counted then.
            subs = [f'{base}.{a.name}' for a in node.names if f'{base}.{a.name}' in MODULES]
            names.extend(subs or [base])
    return names


def _part(module: str) -> str:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else ''


def test_layer_contracts() -> None:
    """import-linter's contracts (.importlinter): imports point down, no import circle."""
    lint = Path(sys.executable).with_name('lint-imports')
    done = subprocess.run([str(lint), '--config', str(ROOT / '.importlinter'), '--no-cache'],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]


def test_core_imports_only_numpy_and_the_standard_library() -> None:
    """core/ (and _fs) stay importable on a robot with NumPy alone."""
    allowed = set(sys.stdlib_module_names) | {'numpy', '__future__'}
    wrong = []
    for module, path in MODULES.items():
        if _part(module) not in ('core', '_fs'):
            continue
        for name in _imports(path, module):
            top = name.split('.')[0]
            if top == NAME:
                if _part(name) not in ('core', '_fs'):
                    wrong.append(f'{module} -> {name}')
            elif top not in allowed:
                wrong.append(f'{module} -> {name}')
    assert not wrong, 'core imports outside numpy/stdlib:\n' + '\n'.join(sorted(wrong))


def _private(name: str) -> bool:
    return name.startswith('_') and not name.startswith('__')


def _defined_private(tree: ast.AST) -> set[str]:
    """Private names a module defines: functions, classes, globals, attributes of self."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
    return {n for n in names if _private(n)}


def _module_aliases(tree: ast.AST, module: str, path: Path) -> set[str]:
    """Local names bound to a module of the package (``import x.y as m``, ``from x import y``)."""
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            aliases.update(a.asname or a.name for a in node.names
                           if a.name.startswith(NAME) and (a.asname or '.' not in a.name))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            aliases.update(a.asname or a.name for a in node.names
                           if f'{base}.{a.name}' in MODULES)
    return aliases


def _is_self(value: ast.expr) -> bool:
    if isinstance(value, ast.Name):
        return value.id in ('self', 'cls')
    return (isinstance(value, ast.Call) and isinstance(value.func, ast.Name)
            and value.func.id == 'super')


def _reaches(trees: dict[str, ast.Module]) -> list[str]:
    """Every ``from x import _name`` and ``x._name`` of another module (see the test below)."""
    defined = {m: _defined_private(t) for m, t in trees.items()}
    wrong = []
    for module, tree in trees.items():
        aliases = _module_aliases(tree, module, MODULES.get(module, PKG / 'x.py'))
        elsewhere = set().union(*(d for m, d in defined.items() if m != module))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or '').startswith(NAME):
                wrong.extend(f'{module}: from {node.module} import {a.name}'
                             for a in node.names if _private(a.name))
            elif isinstance(node, ast.Attribute) and _private(node.attr):
                value = node.value
                if isinstance(value, ast.Name) and value.id in aliases or (
                        not _is_self(value) and node.attr in elsewhere
                        and node.attr not in defined[module]):
                    wrong.append(f'{module}:{node.lineno}: {ast.unparse(node)}')
    return wrong


def test_no_private_names_across_modules() -> None:
    """No ``from x import _name``, no ``x._name`` of another module of the package.

    ``x._name`` counts when ``x`` is a module of the package (``conversions._NS``), and when
    ``x`` is any other object than ``self``/``cls``/``super()`` and ``_name`` is a private
    name that only another module of the package defines (``self.online._gap_ns`` in the
    node, reaching into ``core.detector``). Private attributes of other libraries' objects
    are not this rule (a fast path into a library needs a bench figure and an adapter).
    """
    trees = {m: ast.parse(p.read_text(encoding='utf-8')) for m, p in MODULES.items()}
    wrong = _reaches(trees)
    assert not wrong, '\n'.join(wrong)


def test_private_name_check_finds_reaches() -> None:
    """The rule on modules written here: each form of reaching in is found, own names not."""
    trees = {
        f'{NAME}.core.fake': ast.parse('class D:\n    def __init__(self):\n'
                                       '        self._gap_ns = 1\n        self._x = 2\n'),
        f'{NAME}.cli.fake': ast.parse(
            'from gaze_object_detector.ros import conversions\n'
            'from gaze_object_detector.core.detector import _hidden\n'
            'class N:\n    def __init__(self):\n        self._x = 0\n'
            '    def f(self, node):\n'
            '        return conversions._NS, node.online._gap_ns, self._gap_ns, node._x, '
            'node._other_library\n'),
    }
    assert sorted(_reaches(trees)) == [
        f'{NAME}.cli.fake: from {NAME}.core.detector import _hidden',
        f'{NAME}.cli.fake:7: conversions._NS', f'{NAME}.cli.fake:7: node.online._gap_ns']


@pytest.mark.parametrize('module', sorted(MODULES))
def test_module_and_function_size(module: str) -> None:
    """No module over 600 lines (a warning from 400); no function over 60 without a comment."""
    path = MODULES[module]
    source = path.read_text(encoding='utf-8')
    lines = source.split('\n')
    assert len(lines) <= MAX_MODULE_LINES + 1, f'{path.name}: {len(lines)} lines'
    if len(lines) > WARN_MODULE_LINES + 1:
        warnings.warn(f'{path.name}: {len(lines) - 1} lines (over {WARN_MODULE_LINES}: '
                      'a review signal, find its second idea)', stacklevel=1)
    long = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            justified = first >= 2 and lines[first - 2].strip().startswith('#')
            if n > MAX_FUNCTION_LINES and not justified:
                long.append(f'{node.name} ({n} lines, line {node.lineno})')
    assert not long, f'{path.name}: functions over {MAX_FUNCTION_LINES} lines: {long}'
