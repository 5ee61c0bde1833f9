"""Params files given to ``tyre_wave_node``: finding them on the command line, re-keying and checking them.

ROS applies a ``tyre_wave_node:`` block only to the node in the root
namespace; the model library and ``tyre-wave --config`` read it in any
namespace.  :func:`rekey_params_files` hands rcl a copy of such a file keyed
``/**:``, and :func:`check_params_files` refuses a file none of whose blocks
reaches the node.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

from .model.parameters import NODE_NAME, ParameterError

__all__ = ['check_params_files', 'params_files', 'rekey_params_files']


def _params_file_indices(argv: Sequence[str]) -> list[int]:
    """Return the indices in ``argv`` of the paths that follow ``--params-file`` among the ROS arguments."""
    indices, in_ros_args = [], False
    for i, token in enumerate(argv):
        if token == '--ros-args':
            in_ros_args = True
        elif token == '--':
            in_ros_args = False
        elif in_ros_args and token == '--params-file' and i + 1 < len(argv):
            indices.append(i + 1)
    return indices


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` paths among the ROS arguments of ``argv``."""
    return [argv[i] for i in _params_file_indices(argv)]


def _key_matches(key: str, fully_qualified_name: str) -> bool:
    """Whether a params-file node key (``/**``, ``/ns/*``, ``tyre_wave_node``, ...) applies to the node, as rcl does."""
    key = key if key.startswith('/') else '/' + key
    # '/**' is any number (also none) of name tokens, '*' exactly one token.
    pattern = ''.join('(/[^/]+)*' if part == '/**' else '[^/]+' if part == '*' else re.escape(part)
                      for part in re.split(r'(/\*\*|\*)', key))
    return re.fullmatch(pattern, fully_qualified_name) is not None


def _node_keys(path: str) -> list[str] | None:
    """Return the top-level keys of a params file, or None if it is not a readable YAML mapping."""
    import yaml

    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None  # rcl reads the file itself and refuses it with its own message
    return [str(k) for k in document] if isinstance(document, dict) else None


_BARE_KEY = re.compile(rf'^(["\']?)/?{NODE_NAME}\1[ \t]*:', re.M)


def rekey_params_files(argv: Sequence[str], directory: str) -> list[str]:
    """Return ``argv`` with each params file keyed by the bare node name replaced by a copy keyed ``/**``.

    ROS applies a ``tyre_wave_node:`` block only to the node in the root
    namespace; the model library and ``tyre-wave --config`` read it whatever
    the namespace.  So that one file means the same tyre everywhere, a file
    whose only block for this node is ``tyre_wave_node:`` (or
    ``/tyre_wave_node:``) and that has no ``/**:`` block is handed to rcl as a
    copy in ``directory`` keyed ``/**:``.  Nothing changes in the root
    namespace; rcl still applies the files in order and ``-p`` after them.
    """
    out = list(argv)
    for i in _params_file_indices(argv):
        path = argv[i]
        keys = _node_keys(path)
        if not keys or '/**' in keys or not ({NODE_NAME, f'/{NODE_NAME}'} & set(keys)):
            continue
        with open(path, encoding='utf-8') as stream:
            text, count = _BARE_KEY.subn('/**:', stream.read())
        if count != 1:
            continue
        copy = os.path.join(directory, f'{i}_{os.path.basename(path)}')
        with open(copy, 'w', encoding='utf-8') as stream:
            stream.write(text)
        if '/**' in (_node_keys(copy) or ()):
            out[i] = copy
    return out


def check_params_files(files: Sequence[str], fully_qualified_name: str) -> None:
    """Refuse a params file of which ROS would apply nothing to this node.

    ROS applies a block only if its key matches the node's fully qualified
    name (``/front_left/tyre_wave_node``) or a wildcard (``/**``); a file that
    has only blocks for other nodes (``/rear_right/tyre_wave_node:`` given to
    the front-left node) would leave the node on the default tyre.  Call after
    :func:`rekey_params_files`.

    Raises
    ------
    ParameterError
        A file has node blocks but none of them applies to this node.
    """
    for path in files:
        keys = _node_keys(path)
        if keys and not any(_key_matches(k, fully_qualified_name) for k in keys):
            raise ParameterError(
                f'params file {path} has parameters only for {", ".join(map(repr, keys))}, none of which reaches '
                f'this node ({fully_qualified_name}), so it would run the default tyre; key the file '
                f"'{NODE_NAME}:' or '/**:' (any namespace), or '{fully_qualified_name}:'")
