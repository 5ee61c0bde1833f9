"""Params files and the command line of both nodes: read once, checked, in the order rcl reads them.

Everything a user can get wrong at start-up is refused here, before rcl sees
it, with one line naming the user's file (never a temporary copy), the line
and column where that applies, and what is allowed:

* arguments outside ``--ros-args`` (``tyre_wave_node --params-file x.yaml``
  would otherwise run the default tyre) and ``-r __ns:=name`` without the
  leading slash;
* a params file that is missing, unreadable, not a regular file (a FIFO
  would block the start for ever), larger than :data:`MAX_FILE_BYTES`, not
  UTF-8, not YAML (line and column), empty or comment-only, a bare scalar,
  with YAML aliases or tags (rcl ignores tags, so ``!bar 2.0e5`` would not
  mean what it says), without ``ros__parameters`` under a node key, with
  more than :data:`MAX_PARAMETERS` parameters or a string longer than
  :data:`MAX_STRING_CHARS`;
* a file none of whose blocks reaches the node, or whose blocks for it set
  nothing (:func:`check_reaches_node`, called once the node knows its name);
  for ``spectrum_estimator_node``, a block keyed by its bare name while it
  runs in a namespace (:func:`check_bare_blocks`).

Each file is read and parsed once (PyYAML's C parser where available).  rcl
then parses the file (or its re-keyed copy) itself, as it always does.

Which value each parameter then gets (rcl's matching, the last value
given wins, a bare ``tyre_wave_node:`` block in any namespace) is
:mod:`~tyre_wave_ros.ros.precedence`; :class:`CommandLine` lists every value
the command line gives, in rcl's order.  (A file whose only block for the node
is keyed by the bare ``tyre_wave_node`` name, without a ``/**`` block, is
handed to rcl as a copy keyed ``/**``: :func:`prepare_command_line`.)
"""

from __future__ import annotations

import functools
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..core.safe_files import InputFileError, open_input_file, yaml_loader
from ..model.parameters import MAX_PARAMETER_FILE_BYTES, NODE_NAME, ParameterError
from .precedence import Assignment, applies, block_assignments, is_bare_key, key_matches, rule_assignment

__all__ = ['MAX_FILE_BYTES', 'MAX_PARAMETERS', 'MAX_STRING_CHARS', 'CommandLine', 'ParamsFile', 'blocks_for_node',
           'check_bare_blocks', 'check_reaches_node', 'file_assignments', 'files_defining', 'key_matches',
           'non_ros_arguments', 'parameter_source', 'params_files', 'prepare_command_line', 'read_params_file',
           'usage', 'value_text']

#: Largest params file read, bytes (a full tyre with comments is about 3 kB; ``ros2 param dump`` about 2 kB):
#: the library's bound, so that every CLI command and the node accept the same files.
MAX_FILE_BYTES = MAX_PARAMETER_FILE_BYTES
#: Most parameters in one params file (a full tyre with every node and QoS setting has under 100).
MAX_PARAMETERS = 2000
#: Longest string value accepted in a params file or a runtime update, characters.
MAX_STRING_CHARS = 1000


@dataclass
class ParamsFile:
    """One ``--params-file`` as the user gave it, parsed once.

    ``blocks`` maps each top-level node key to its flat parameters
    (``{'sidewall.thickness_m': 0.0085, ...}``), in the file's order;
    ``rcl_path`` is the file rcl is given (the user's file, or the re-keyed copy).
    """

    path: str
    blocks: dict[str, dict[str, Any]]
    text: str = field(repr=False, default='')
    rcl_path: str = ''


@dataclass
class CommandLine:
    """The checked command line: ``argv`` for ``rclpy.init``, its params files and every value it gives, in order."""

    argv: list[str]
    files: list[ParamsFile]
    assignments: list[Assignment] = field(default_factory=list)

    def user_path(self, text: str) -> str:
        """Return ``text`` with every re-keyed copy's path replaced by the user's path."""
        for f in self.files:
            if f.rcl_path != f.path:
                text = text.replace(f.rcl_path, f.path)
        return text


def usage(program: str = NODE_NAME,
          summary: str = ('The tyre wave model as a ROS 2 node: service get_dynamic_stiffness, '
                          'contact_patch/displacement_spectrum -> hub/force_spectrum, /diagnostics.'),
          params_example: str = 'tyre and node parameters (ROS 2 params YAML, e.g. config/default_tyre.yaml)',
          p_example: str = 'pressure_pa:=220000.0',
          see_also: str = ('Parameters: "tyre-wave params" and docs/parameters.md; node settings, QoS overrides and '
                           'diagnostics: docs/node.md.')) -> str:
    """Return the ``--help`` text of a node executable (``tyre_wave_node`` by default)."""
    return (f'usage: {program} [-h] --ros-args [--params-file FILE] [-p NAME:=VALUE] [-r __ns:=/NAMESPACE] '
            '[-r FROM:=TO] [--log-level LEVEL] ...\n\n'
            f'{summary}\n\n'
            'Every option is a ROS argument and goes after --ros-args:\n'
            f'  --params-file FILE    {params_example};\n'
            '                        files and -p are applied in command-line order: the last value given wins\n'
            '                        (docs/parameters.md, "Which block applies")\n'
            f'  -p NAME:=VALUE        one parameter, e.g. -p {p_example}\n'
            '  -r __ns:=/NAMESPACE   run in a namespace, e.g. -r __ns:=/front_left (absolute: starts with /)\n'
            '  -r FROM:=TO           remap a topic or service name\n\n'
            f'{see_also}\n\n'
            'Environment: TYRE_WAVE_KEEP_FREED_MEMORY=0 leaves glibc malloc at its default (the node keeps '
            'freed memory for reuse; docs/node.md).\n')


def _ros_argument_spans(argv: Sequence[str]) -> list[tuple[int, int]]:
    """Return ``[start, end)`` index ranges of the tokens inside ``--ros-args ... [--]`` (flag excluded)."""
    spans, start = [], None
    for i, token in enumerate(argv):
        if start is None and token == '--ros-args':
            start = i + 1
        elif start is not None and token == '--':
            spans.append((start, i))
            start = None
    if start is not None:
        spans.append((start, len(argv)))
    return spans


def _ros_options(argv: Sequence[str], names: Iterable[str]) -> list[int]:
    """Return the indices in ``argv`` of the values that follow one of the options ``names`` among the ROS arguments."""
    wanted = set(names)
    indices = []
    for start, end in _ros_argument_spans(argv):
        i = start
        while i < end - 1:
            if argv[i] in wanted:
                indices.append(i + 1)
                i += 2
            else:
                i += 1
    return indices


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` paths among the ROS arguments of ``argv``."""
    return [argv[i] for i in _ros_options(argv, ('--params-file',))]


def non_ros_arguments(argv: Sequence[str]) -> list[str]:
    """Return the tokens of ``argv`` (after the program name) outside ``--ros-args ... [--]``."""
    inside = {i for start, end in _ros_argument_spans(argv) for i in range(start - 1, end + 1)}
    return [token for i, token in enumerate(argv[1:], 1) if i not in inside and token != '--']


def _check_remaps(argv: Sequence[str]) -> None:
    for i in _ros_options(argv, ('-r', '--remap')):
        rule = argv[i]
        target = rule.split(':=', 1)[1] if ':=' in rule else None
        if rule.split(':=', 1)[0].rsplit(':', 1)[-1] == '__ns' and target is not None and not target.startswith('/'):
            raise ParameterError(f'{argv[i - 1]} {rule}: a namespace must be absolute; '
                                 f'write {argv[i - 1]} {rule.split(":=", 1)[0]}:=/{target}')


def _where(path: str, mark: Any) -> str:
    return f'{path}:{mark.line + 1}:{mark.column + 1}' if mark is not None else path


def _tag_text(tag: str) -> str:
    return '!!' + tag[len('tag:yaml.org,2002:'):] if tag.startswith('tag:yaml.org,2002:') else tag


@functools.cache
def _params_loader() -> type:
    """Return the project's YAML loader refusing explicit tags (``!bar``, ``!!python/object``, ``!!str``).

    rcl reads a tagged scalar as if the tag were not there (``!!str 5`` is the integer 5), and PyYAML's safe
    loader cannot construct an unknown tag: neither reading means what the file says.
    """
    import yaml

    class ParamsLoader(yaml_loader()):  # type: ignore[misc, valid-type]  # a class made at run time
        path = ''

        def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 (PyYAML API)
            event = self.peek_event()
            tag = getattr(event, 'tag', None)
            if tag not in (None, '!') and not isinstance(event, yaml.AliasEvent):
                raise ParameterError(f'{_where(self.path, event.start_mark)}: YAML tag {_tag_text(tag)} is not '
                                     'allowed in a params file (ROS ignores tags, so it would not mean what it '
                                     'says); write the plain value')
            return super().compose_node(parent, index)

    return ParamsLoader


def _flatten(path: str, node: Any, prefix: str, out: dict[str, Any], seen: set[int], loader: Any) -> None:
    """Flatten a composed ``ros__parameters`` mapping into ``out`` (``a.b.c``), refusing aliases and bounding size."""
    import yaml

    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise ParameterError(f'{_where(path, key_node.start_mark)}: a parameter name must be a plain string')
        name = f'{prefix}{key_node.value}'
        if id(value_node) in seen:
            raise ParameterError(f'{_where(path, value_node.start_mark)}: YAML aliases (*name) are not allowed in a '
                                 'params file; write the values out')
        if isinstance(value_node, yaml.MappingNode):
            seen.add(id(value_node))
            _flatten(path, value_node, name + '.', out, seen, loader)
            continue
        if isinstance(value_node, yaml.SequenceNode):
            seen.add(id(value_node))
        value = loader.construct_object(value_node, deep=True)
        if isinstance(value, str) and len(value) > MAX_STRING_CHARS:
            raise ParameterError(f'{_where(path, value_node.start_mark)}: parameter {name!r} is a string of '
                                 f'{len(value)} characters; at most {MAX_STRING_CHARS} are allowed')
        if name in out:
            raise ParameterError(f'{_where(path, key_node.start_mark)}: parameter {name!r} is given twice')
        out[name] = value
        if len(out) > MAX_PARAMETERS:
            raise ParameterError(f'{_where(path, key_node.start_mark)}: more than {MAX_PARAMETERS} parameters; '
                                 'a tyre has about 60 (see "tyre-wave params")')


def _read_bytes(path: str) -> bytes:
    """Return at most ``MAX_FILE_BYTES + 1`` bytes of a regular file; a FIFO or device is refused before it is read."""
    label = f'params file {path}'
    try:
        with open_input_file(path, 'params file') as stream:
            size = os.fstat(stream.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise ParameterError(f'{label}: {size / 1024:.0f} kB; at most {MAX_FILE_BYTES // 1024} kB is read '
                                     '(a full tyre is about 3 kB)')
            data = stream.read(MAX_FILE_BYTES + 1)
    except InputFileError as exc:
        raise ParameterError(str(exc)) from None
    except OSError as exc:
        raise ParameterError(f'{label}: cannot read it ({exc.strerror})') from None
    if len(data) > MAX_FILE_BYTES:
        raise ParameterError(f'{label}: more than {MAX_FILE_BYTES // 1024} kB; a full tyre is about 3 kB')
    return data


def read_params_file(path: str, node_name: str = NODE_NAME) -> ParamsFile:
    """Read, parse (once) and check the structure of one params file (``node_name`` is named in the refusals).

    Raises
    ------
    ParameterError
        The file is missing, unreadable, not a regular file, too large, not
        UTF-8, not YAML, tagged, not a mapping of node keys to
        ``ros__parameters`` mappings, empty, or has too many or too long
        values; the message names the file (and the line and column where
        that applies).
    """
    import yaml

    label = f'params file {path}'
    data = _read_bytes(path)
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ParameterError(f'{label}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); '
                             'save it as UTF-8') from None
    loader = _params_loader()(text)
    loader.path = path
    try:
        try:
            document = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            problem = exc.problem or exc.context or 'not valid YAML'
            raise ParameterError(f'{_where(path, exc.problem_mark)}: not valid YAML ({problem})') from None
        except yaml.YAMLError as exc:
            raise ParameterError(f'{label}: not valid YAML ({str(exc).splitlines()[0]})') from None
        shape = f"a ROS 2 params file is a mapping '{node_name}: ros__parameters: {{name: value, ...}}'"
        if document is None:
            raise ParameterError(f'{label}: sets nothing (the file is empty or only comments); {shape}')
        if not isinstance(document, yaml.MappingNode):
            what = 'a list' if isinstance(document, yaml.SequenceNode) else f'the value {document.value[:40]!r}'
            raise ParameterError(f'{_where(path, document.start_mark)}: holds {what}, not node blocks; {shape}')
        if not document.value:
            raise ParameterError(f'{label}: sets nothing (an empty mapping); {shape}')
        blocks: dict[str, dict[str, Any]] = {}
        seen: set[int] = set()
        for key_node, block in document.value:
            key = str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else '?'
            here = _where(path, key_node.start_mark)
            if not isinstance(key_node, yaml.ScalarNode) or not key:
                raise ParameterError(f'{here}: a node key must be a name such as {node_name!r} or /**; {shape}')
            if id(block) in seen:
                raise ParameterError(f'{_where(path, block.start_mark)}: YAML aliases (*name) are not allowed in a '
                                     'params file; write the values out')
            seen.add(id(block))
            if not isinstance(block, yaml.MappingNode) or not block.value:
                raise ParameterError(f"{here}: {key!r} must hold 'ros__parameters:' with the parameters; {shape}")
            names = [k.value if isinstance(k, yaml.ScalarNode) else '?' for k, _ in block.value]
            if names != ['ros__parameters']:
                wrong = next((k for k, _ in block.value if k.value != 'ros__parameters'), block.value[0][0])
                raise ParameterError(f"{_where(path, wrong.start_mark)}: {key!r} holds {wrong.value!r}; the only key "
                                     f"allowed there is 'ros__parameters' (check its spelling); {shape}")
            parameters = block.value[0][1]
            flat: dict[str, Any] = {}
            if isinstance(parameters, yaml.MappingNode):
                _flatten(path, parameters, '', flat, seen, loader)
            elif not (isinstance(parameters, yaml.ScalarNode) and parameters.value in ('', '~', 'null')):
                raise ParameterError(f"{_where(path, parameters.start_mark)}: 'ros__parameters' of {key!r} must be "
                                     'a mapping of parameter names to values')
            if key in blocks:
                raise ParameterError(f'{here}: node key {key!r} appears twice')
            blocks[key] = flat
    finally:
        loader.dispose()
    return ParamsFile(path=path, blocks=blocks, text=text, rcl_path=path)


_BARE_KEY = re.compile(rf'^(["\']?)/?{NODE_NAME}\1[ \t]*:', re.M)


def _rekeyed_copy(params: ParamsFile, index: int, directory: str) -> str:
    """Return the path rcl should read: a copy keyed ``/**`` if the file's only block for us is the bare name."""
    keys = set(params.blocks)
    if '/**' in keys or not ({NODE_NAME, f'/{NODE_NAME}'} & keys):
        return params.path
    text, count = _BARE_KEY.subn('/**:', params.text)
    if count != 1:
        return params.path
    copy = os.path.join(directory, f'{index}_{os.path.basename(params.path)}')
    with open(copy, 'w', encoding='utf-8') as stream:
        stream.write(text)
    return copy


def file_assignments(params: ParamsFile, position: int = 0) -> list[Assignment]:
    """Return every value of a params file as an assignment (:mod:`~tyre_wave_ros.ros.precedence`), in file order."""
    return block_assignments(params.blocks, f'params file {params.path}', position, params.rcl_path != params.path)


def prepare_command_line(argv: Sequence[str], directory: str, program: str = NODE_NAME,
                         rekey_bare_blocks: bool = True) -> CommandLine:
    """Check the command line and every params file in it; return what ``rclpy.init`` should get.

    ``directory`` receives the re-keyed copies (see the module docstring; none
    unless ``rekey_bare_blocks``).  Nothing changes in the root namespace; rcl
    still applies the files in order and ``-p`` after them.  ``program`` names
    the executable in the refusals.

    Raises
    ------
    ParameterError
        An argument outside ``--ros-args``, a relative ``__ns`` remap, or a
        bad params file (:func:`read_params_file`).
    """
    argv = list(argv)
    extra = non_ros_arguments(argv)
    if extra:
        raise ParameterError(
            f'unexpected argument(s) {" ".join(extra)!r} outside --ros-args; every option of {program} is a ROS '
            f'argument, e.g. {program} --ros-args --params-file FILE (see {program} --help)')
    _check_remaps(argv)
    files: list[ParamsFile] = []
    assignments: list[Assignment] = []
    file_indices = set(_ros_options(argv, ('--params-file',)))
    for i in sorted(file_indices | set(_ros_options(argv, ('-p', '--param')))):
        if i in file_indices:
            params = read_params_file(argv[i], program)
            if rekey_bare_blocks:
                params.rcl_path = _rekeyed_copy(params, i, directory)
                argv[i] = params.rcl_path
            files.append(params)
            assignments += file_assignments(params, len(assignments))
        else:
            rule = rule_assignment(argv[i], len(assignments))
            if rule is not None:
                assignments.append(rule)
    return CommandLine(argv=argv, files=files, assignments=assignments)


def blocks_for_node(files: Sequence[ParamsFile], fully_qualified_name: str,
                    bare_node_name: str | None = NODE_NAME) -> list[tuple[str, dict[str, Any]]]:
    """Return ``(file, parameters)`` of every block that reaches the node, in command-line order.

    ``bare_node_name``: a block keyed by this bare name reaches the node in any namespace (None: as rcl says).
    """
    out = []
    for params in files:
        for key, values in params.blocks.items():
            if applies(key, fully_qualified_name, bare_node_name):
                out.append((params.path, values))
    return out


def check_reaches_node(files: Sequence[ParamsFile], fully_qualified_name: str, node_name: str = NODE_NAME,
                       bare_blocks: bool = True) -> None:
    """Refuse a params file of which ROS would apply nothing to this node.

    ROS applies a block only if its key matches the node's fully qualified
    name (``/front_left/tyre_wave_node``) or a wildcard (``/**``); a file that
    has only blocks for other nodes (``/rear_right/tyre_wave_node:`` given to
    the front-left node), or whose blocks for it are empty, would leave the
    node on its defaults.  ``bare_blocks``: a block keyed by the bare
    ``node_name`` reaches the node in any namespace.

    Raises
    ------
    ParameterError
        A file has no block, or only empty blocks, for this node.
    """
    for params in files:
        mine = blocks_for_node([params], fully_qualified_name, node_name if bare_blocks else None)
        keys = list(params.blocks)
        if not mine:
            bare = f"'{node_name}:' or " if bare_blocks else ''
            dump = ' ("tyre-wave param dump" writes files that move between namespaces)' if bare_blocks else ''
            raise ParameterError(
                f'params file {params.path} has parameters only for {", ".join(map(repr, keys))}, none of which '
                f'reaches this node ({fully_qualified_name}), so it would run on its defaults; key the file '
                f"{bare}'/**:' (any namespace), or '{fully_qualified_name}:'{dump}")
        if not any(values for _, values in mine):
            raise ParameterError(f'params file {params.path} sets nothing for {fully_qualified_name} (its '
                                 "'ros__parameters' are empty); give at least one parameter")


def check_bare_blocks(files: Sequence[ParamsFile], node_name: str, namespace: str,
                      fully_qualified_name: str) -> None:
    """Refuse a params file whose block is keyed with the bare node name while the node runs in a namespace.

    rcl applies a block ``spectrum_estimator_node:`` only to ``/spectrum_estimator_node``: in a wheel's
    namespace the file was silently ignored and the node ran on its defaults.  (``tyre_wave_node`` applies
    such a block in any namespace instead, see the module docstring.)

    Raises
    ------
    ParameterError
        Naming the file, the key and the keys that would reach this node.
    """
    if namespace in ('', '/'):
        return
    for params in files:
        for key in params.blocks:
            if is_bare_key(key, node_name):
                raise ParameterError(
                    f'{params.path}: the block {key!r} applies only to /{node_name}, not to this node '
                    f'{fully_qualified_name}, so none of its parameters would be used; key it '
                    f'"/**/{node_name}:" (any namespace) or "{fully_qualified_name}:"')


def files_defining(files: Sequence[ParamsFile], fully_qualified_name: str, name: str) -> list[str]:
    """Return the params files whose blocks for this node set ``name``."""
    return sorted({path for path, values in blocks_for_node(files, fully_qualified_name) if name in values})


def value_text(value: Any, limit: int = 60) -> str:
    """Return ``repr(value)`` cut to ``limit`` characters, for messages."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'


def parameter_source(files: Sequence[ParamsFile], fully_qualified_name: str, name: str) -> str:
    """Return where a parameter override came from: ``params file X`` or ``the command line (-p)``."""
    paths = files_defining(files, fully_qualified_name, name)
    return f'params file {paths[-1]}' if paths else 'the command line (-p) or the launch file'
