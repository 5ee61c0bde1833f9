"""Which value each parameter of a node gets from its command line: rcl's matching and the precedence of values.

Which blocks reach the node is rcl's matching (:func:`key_matches`).  Among
them, and ``-p``, the value given last on the command line wins, as ROS
documents it ("the last definition of a parameter takes effect").  rclpy
(Jazzy, 7.1) applies it with two flaws, which :func:`override_corrections`
undoes: rcl merges every file and ``-p`` into one table per node key (``-p``
is key ``/**``) and rclpy applies the keys in the order they first appeared,
so a ``-p`` after a file lost to that file's block if an earlier ``-p`` had
created ``/**`` first; and within a key rcl keeps one value per type and
rclpy takes the first type set (bool, integer, double, string, the arrays),
so a later value of another type was ignored
(``--params-file f.yaml -p pressure_pa:=abc`` served the file's 2 bar, an
integer in one file beat a double in a later one).  :func:`rcl_values` is
what rclpy gives, :func:`intended_values` what the command line means.

ROS applies a ``tyre_wave_node:`` block only to the node in the root
namespace; the model library and ``tyre-wave --config`` read it in any
namespace.  So that one file means the same tyre everywhere, such a bare
block also reaches a ``tyre_wave_node`` in a namespace, without contradicting
rcl: a block rcl applies to the node with any key but ``/**``
(``/y/tyre_wave_node``, ``/y/*``, ``/**/tyre_wave_node``) always wins over it;
against ``/**`` blocks and ``-p`` the later on the command line wins.

Standard library and PyYAML only (the values are parsed as rcl parses them: YAML).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..core.safe_files import yaml_loader
from ..model.parameters import NODE_NAME

__all__ = ['ANY_NODE', 'RCL_TYPES', 'Assignment', 'applies', 'block_assignments', 'intended_values', 'is_bare_key',
           'key_matches', 'override_corrections', 'rcl_type', 'rcl_values', 'rule_assignment']

#: rcl's value types in the order rclpy takes them when rcl holds several for one parameter.
RCL_TYPES = ('bool', 'integer', 'double', 'string', 'byte_array', 'bool_array', 'integer_array', 'double_array',
             'string_array')
#: The node key of ``-p NAME:=VALUE`` in rcl's table (and of a re-keyed bare block).
ANY_NODE = '/**'


@dataclass(frozen=True)
class Assignment:
    """One value the command line gives a parameter: from a block of a params file, or from ``-p``.

    ``key`` is the node key as the user wrote it (``/**`` for ``-p NAME:=VALUE``, ``node`` for
    ``-p node:NAME:=VALUE``), ``rcl_key`` the key rcl is given (``/**`` for a re-keyed bare block);
    ``position`` orders the assignments as rcl reads them; ``value`` is None where it could not be parsed here
    (rcl then decides alone).
    """

    key: str
    rcl_key: str
    name: str
    value: Any
    position: int
    source: str


def key_matches(key: str, fully_qualified_name: str) -> bool:
    """Whether a params-file node key (``/**``, ``/ns/*``, ``tyre_wave_node``, ...) applies to the node, as rcl does."""
    key = key if key.startswith('/') else '/' + key
    # '/**' is any number (also none) of name tokens, '*' exactly one token.
    pattern = ''.join('(/[^/]+)*' if part == '/**' else '[^/]+' if part == '*' else re.escape(part)
                      for part in re.split(r'(/\*\*|\*)', key))
    return re.fullmatch(pattern, fully_qualified_name) is not None


def is_bare_key(key: str, node_name: str = NODE_NAME) -> bool:
    """Whether ``key`` is the node's bare name (``tyre_wave_node`` or ``/tyre_wave_node``)."""
    return key in (node_name, f'/{node_name}')


def block_assignments(blocks: Mapping[str, Mapping[str, Any]], source: str, position: int = 0,
                      rekeyed: bool = False) -> list[Assignment]:
    """Return the values of a params file's ``blocks`` (node key -> parameters) as assignments, in file order.

    ``source`` names the file in messages; ``position`` numbers the first one; ``rekeyed``: rcl is given a copy
    in which the bare ``tyre_wave_node`` key reads ``/**``.
    """
    out = []
    for key, values in blocks.items():
        rcl_key = ANY_NODE if rekeyed and is_bare_key(key) else key
        for name, value in values.items():
            out.append(Assignment(key, rcl_key, name, value, position + len(out), source))
    return out


def rule_assignment(rule: str, position: int) -> Assignment | None:
    """Return the assignment of one ``-p [node:]NAME:=VALUE`` (its value as rcl parses it: YAML), or None."""
    import yaml

    if ':=' not in rule:
        return None
    target, text = rule.split(':=', 1)
    key, _, name = target.rpartition(':')
    key = key or ANY_NODE
    try:
        value = yaml.load(text, Loader=yaml_loader())  # noqa: S506 (a SafeLoader)
    except (yaml.YAMLError, RecursionError, ValueError):
        value = None
    if isinstance(value, dict | type(None)):
        value = None
    return Assignment(key, key, name, value, position, f'the command line (-p {target})')


def rcl_type(value: Any) -> str | None:
    """Return the rcl type (:data:`RCL_TYPES`) of a parsed value, or None for one rcl cannot hold."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, bytes):
        return 'byte_array'
    if isinstance(value, list) and value:
        kinds = {rcl_type(v) for v in value}
        if len(kinds) == 1 and (kind := kinds.pop()) in ('bool', 'integer', 'double', 'string'):
            return f'{kind}_array'
    return None


def applies(key: str, fully_qualified_name: str, bare_node_name: str | None) -> bool:
    """Whether a block keyed ``key`` reaches the node: rcl's matching, or the bare ``bare_node_name`` (if given)."""
    return key_matches(key, fully_qualified_name) or (bare_node_name is not None and is_bare_key(key, bare_node_name))


def rcl_values(assignments: Sequence[Assignment], fully_qualified_name: str) -> dict[str, Assignment | None]:
    """Return, per parameter, the assignment whose value rcl and rclpy give the node (None: not typed here).

    rcl keeps, for each key rcl is given and parameter, the last value of each type; rclpy applies the matching
    keys in the order of their first appearance and takes the first type of :data:`RCL_TYPES` that is set.
    """
    table: dict[str, dict[str, dict[str | None, Assignment]]] = {}
    for a in assignments:
        table.setdefault(a.rcl_key, {}).setdefault(a.name, {})[rcl_type(a.value)] = a
    out: dict[str, Assignment | None] = {}
    for key, names in table.items():
        if key_matches(key, fully_qualified_name):
            for name, by_type in names.items():
                out[name] = None if None in by_type else next(by_type[t] for t in RCL_TYPES if t in by_type)
    return out


def intended_values(assignments: Sequence[Assignment], fully_qualified_name: str,
                    bare_node_name: str | None = None) -> dict[str, Assignment]:
    """Return, per parameter, the assignment the command line means for the node.

    Of the blocks whose key matches the node (as the user keyed them) and the
    ``-p``, the last given wins, whatever its type.  With ``bare_node_name``, a
    block keyed by that bare name reaches the node in any namespace: it loses to
    every matching block keyed other than ``/**``, and against ``/**`` blocks
    and ``-p`` the later one wins (the module docstring).
    """
    out: dict[str, Assignment] = {}
    named: set[str] = set()           # set by a block that names this node or its namespace
    bare: dict[str, Assignment] = {}
    for a in assignments:
        if key_matches(a.key, fully_qualified_name):
            out[a.name] = a
            if a.key != ANY_NODE:
                named.add(a.name)
        elif bare_node_name is not None and is_bare_key(a.key, bare_node_name):
            bare[a.name] = a
    for name, a in bare.items():
        if name not in named and (name not in out or a.position > out[name].position):
            out[name] = a
    return out


def override_corrections(assignments: Sequence[Assignment], fully_qualified_name: str,
                         actual: Mapping[str, tuple[str, Any]], bare_node_name: str | None = None
                         ) -> dict[str, Assignment]:
    """Return the overrides the node must replace so that each parameter has the value the command line means.

    ``actual`` is what rclpy gave the node: parameter name -> (rcl type, value).
    Only where this module's reading of rcl's table predicts rclpy's value
    exactly (so both parsed the values alike) is a value replaced; elsewhere
    rcl decides.
    """
    predicted = rcl_values(assignments, fully_qualified_name)
    out = {}
    for name, wanted in intended_values(assignments, fully_qualified_name, bare_node_name).items():
        kind = rcl_type(wanted.value)
        if kind is None:
            continue
        got = actual.get(name)
        guess = predicted.get(name, ...)
        if guess is None:
            continue
        if guess is ...:
            agrees = got is None
        else:
            agrees = got is not None and got == (rcl_type(guess.value), guess.value)
        if agrees and got != (kind, wanted.value):
            out[name] = wanted
    return out
