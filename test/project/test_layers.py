"""The package's structure: imports run downwards between its subpackages, no import cycles, small modules.

The import graph is built from the source (``ast``), with every import statement
counted wherever it stands: at module level, inside a function (a lazy import)
or under ``if TYPE_CHECKING``.  ``from . import x`` counts as importing module
``x`` when ``x`` is a module.  The graph is of modules, not of packages: a
module's implicit import of its parent package's ``__init__`` is not an edge.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

from helpers.paths import REPO

PACKAGE = REPO / 'tyre_wave_ros'
TOP = 'tyre_wave_ros'

#: Rank of each subpackage: a module may import modules of its own subpackage and of lower ranks only.
RANKS = {
    'core': 0, 'process': 0,
    'model': 1, 'signal': 1,
    'plotting': 2, 'ros': 2,
    'bag': 3,
    'campaign': 4,
    'cli': 5,
}
#: Imports across subpackages of the same or a higher rank that the layering allows, as (importer, imported).
ALLOWED_ACROSS = {
    ('bag', 'ros.conversions'), ('bag', 'ros.psd_conversions'),   # bag reuses the message conversions
}
#: Third-party packages a subpackage must never import (directly, at any depth of its own modules).
FORBIDDEN_THIRD_PARTY = {
    'core': ('numpy', 'scipy', 'rclpy', 'rosbags', 'dask', 'distributed', 'matplotlib'),
    'process': ('numpy', 'scipy', 'rclpy', 'rosbags', 'dask', 'distributed', 'matplotlib'),
    'model': ('rclpy', 'rosbags', 'dask', 'distributed', 'matplotlib', 'tyre_wave_interfaces', 'launch'),
    'signal': ('rclpy', 'rosbags', 'dask', 'distributed', 'matplotlib', 'tyre_wave_interfaces', 'launch'),
    'ros': ('dask', 'distributed', 'rosbags'),
    'bag': ('dask', 'distributed', 'rclpy'),
}
#: Modules of the bag package that talk to a live ROS graph (``tyre-wave replay``) and may import rclpy.
RCLPY_IN_BAG = {'tyre_wave_ros.bag.replay'}
#: Longest module, lines, unless its docstring says it is one concept (the words "one concept").
MAX_LINES = 600


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob('*.py'))}


def is_package(module: str) -> bool:
    return MODULES[module].name == '__init__.py'


def imports_of(module: str) -> Iterator[tuple[str, int]]:
    """Yield ``(imported name, line)`` for every import statement of ``module``, resolved to absolute names."""
    tree = ast.parse(MODULES[module].read_text())
    package = module if is_package(module) else module.rpartition('.')[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ''
            yielded = False
            for alias in node.names:
                child = f'{target}.{alias.name}'
                if child in MODULES:
                    yield child, node.lineno
                    yielded = True
            if not yielded:
                yield target, node.lineno


def internal_target(name: str) -> str | None:
    """Return the module of this package that importing ``name`` runs last (its deepest existing prefix)."""
    parts = name.split('.')
    while parts:
        candidate = '.'.join(parts)
        if candidate in MODULES:
            return candidate
        parts.pop()
    return None


def graph() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for module in MODULES:
        for name, _ in imports_of(module):
            if name == TOP or name.startswith(TOP + '.'):
                target = internal_target(name)
                if target and target != module:
                    edges[module].add(target)
    return edges


def subpackage(module: str) -> str | None:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else None


def test_top_level_holds_only_subpackages():
    loose = sorted(p.name for p in PACKAGE.glob('*.py') if p.name != '__init__.py')
    assert not loose, f'modules at the top of tyre_wave_ros/: {loose}; put them in a subpackage'
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / '__init__.py').exists()}
    assert packages == set(RANKS), f'subpackages {sorted(packages)} against the ranks {sorted(RANKS)}'


def test_every_subpackage_says_what_it_holds_and_may_import():
    for name in RANKS:
        doc = ast.get_docstring(ast.parse((PACKAGE / name / '__init__.py').read_text()))
        assert doc and len(doc) > 80, f'tyre_wave_ros/{name}/__init__.py needs a docstring of a paragraph'
        assert 'import' in doc, f'tyre_wave_ros/{name}/__init__.py: its docstring should say what it may import'


def test_no_upward_or_sideways_import():
    bad = []
    for module in MODULES:
        own = subpackage(module)
        if own is None:
            continue
        for name, line in imports_of(module):
            if not (name == TOP or name.startswith(TOP + '.')):
                continue
            target = internal_target(name)
            other = subpackage(target) if target else None
            if other is None or other == own:
                continue
            inner = target.removeprefix(f'{TOP}.')
            if (own, inner) in ALLOWED_ACROSS:
                continue
            if RANKS[other] >= RANKS[own]:
                bad.append(f'{MODULES[module].relative_to(REPO)}:{line}: {own} (rank {RANKS[own]}) imports '
                           f'{target} ({other}, rank {RANKS[other]})')
            if other == 'campaign' and own != 'cli':
                bad.append(f'{MODULES[module].relative_to(REPO)}:{line}: only cli/ may import campaign/')
    assert not bad, '\n'.join(bad)


def test_layers_keep_their_third_party_imports_apart():
    bad = []
    for module in MODULES:
        own = subpackage(module)
        for name, line in imports_of(module):
            top = name.split('.')[0]
            if top in FORBIDDEN_THIRD_PARTY.get(own, ()) and not (top == 'rclpy' and module in RCLPY_IN_BAG):
                bad.append(f'{MODULES[module].relative_to(REPO)}:{line}: {own}/ imports {name}')
    assert not bad, '\n'.join(bad)


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    colour = dict.fromkeys(edges, 0)
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if colour[nxt] == 1:
                return stack[stack.index(nxt):] + [nxt]
            if colour[nxt] == 0 and (found := visit(nxt)):
                return found
        stack.pop()
        colour[node] = 2
        return None

    for node in sorted(edges):
        if colour[node] == 0 and (found := visit(node)):
            return found
    return None


def test_no_import_cycle_lazy_imports_included():
    cycle = find_cycle(graph())
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set()}) is None


def test_a_lazy_upward_import_is_seen(tmp_path):
    tree = ast.parse('def f():\n    from ..cli import main\n')
    [node] = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert node.level == 2 and node.module == 'cli'


def test_no_private_name_imported_across_modules():
    bad = []
    for module in MODULES:
        for node in ast.walk(ast.parse(MODULES[module].read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or '').startswith(TOP)):
                for alias in node.names:
                    if alias.name.startswith('_') and not alias.name.startswith('__'):
                        bad.append(f'{MODULES[module].relative_to(REPO)}:{node.lineno}: imports {alias.name}')
    assert not bad, '\n'.join(bad)


@pytest.mark.parametrize('module', sorted(MODULES))
def test_modules_are_small_or_say_why(module):
    path = MODULES[module]
    lines = path.read_text().count('\n')
    if lines <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(path.read_text())) or ''
    assert 'one concept' in doc.lower(), (f'{path.relative_to(REPO)} has {lines} lines (> {MAX_LINES}); split it, '
                                          'or say in its docstring why it is one concept')
