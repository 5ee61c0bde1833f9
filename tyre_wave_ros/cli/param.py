"""``tyre-wave param get|set|dump|load``: the node's parameters for users without the ``ros2`` command.

These talk to a running ``tyre_wave_node`` through rclpy's parameter services,
as ``ros2 param`` does, with two differences a tyre needs:

* ``load`` (and ``set`` with several parameters) goes through
  ``SetParametersAtomically``: the whole tyre or nothing, with the node's
  reason.  (``ros2 param load`` uses ``SetParameters``, which rclpy applies one
  parameter at a time, so a file that is only valid as a whole half-applies.)
  Read-only parameters in the file (``qos_depth``, ``qos_overrides.*``,
  ``start_type_description_service`` ...) are left out when they equal the
  node's value and refused when they differ (they need a restart).
* ``set`` converts an integer to a double for a double parameter
  (``pressure_pa 250000``); rclpy's type check refuses that at run time, while
  params files accept it.
* ``dump`` writes a file that moves between namespaces: what ``ros2 param
  dump`` writes (names split at ``.``, ``yaml.dump`` with
  ``default_flow_style=False``), but keyed ``tyre_wave_node`` instead of the
  node's fully qualified name, without the QoS overrides that equal the node's
  defaults, and with the others (they name this node's resolved topics) in a
  second block keyed by that name (:func:`dump_text`).  It starts
  (``--params-file``) or loads into (``tyre-wave param load``, ``ros2 param
  load``) the same tyre in any namespace, and the same node, QoS included, in
  its own.
* ``load`` takes the values a node started with the file would get
  (:func:`~tyre_wave_ros.ros.precedence.intended_values`: rcl's precedence,
  a bare ``tyre_wave_node:`` block in any namespace).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from .arguments import CliError
from .ros_session import DEFAULT_TIMEOUT_S, check_timeout, qualified_name, ros_session

__all__ = ['dump_text', 'register']

NODE = 'tyre_wave_node'


def _node_name(args: argparse.Namespace) -> str:
    return qualified_name(args.namespace, args.node)


def _insert(tree: dict[str, Any], name: str, value: Any) -> None:
    """Insert ``a.b.c = value`` as ``{'a': {'b': {'c': value}}}`` (what ``ros2 param dump`` does)."""
    head, sep, rest = name.partition('.')
    if sep:
        _insert(tree.setdefault(head, {}), rest, value)
    else:
        tree[name] = value


def _default_qos(name: str, values: dict[str, Any]) -> bool:
    """Whether QoS override ``name`` of a tyre_wave_node has the value the node uses without it (``qos_depth``)."""
    from ..ros.qos import spectrum_qos

    profile = spectrum_qos(int(values.get('qos_depth', 0)))
    policy = name.rpartition('.')[2]
    default = profile.depth if policy == 'depth' else getattr(getattr(profile, policy, None), 'name', '').lower()
    return policy in ('reliability', 'durability', 'history', 'depth') and values[name] == default


def dump_text(node_name: str, values: dict[str, Any]) -> str:
    """Return the params file of these parameter values that moves between namespaces (see the module docstring).

    ``node_name`` is the node's fully qualified name.  For a ``tyre_wave_node`` the block of everything but the
    QoS overrides is keyed by the bare name (the node applies it in any namespace, and ``ros2 param load``
    without ``--use-wildcard`` reads it), QoS overrides equal to what the node has without them are left out,
    and the others are keyed by ``node_name``: they name this node's topics.  Other nodes: keyed ``/**``.
    """
    import yaml

    tyre = node_name.rpartition('/')[2] == NODE
    anywhere = NODE if tyre else '/**'
    trees: dict[str, dict[str, Any]] = {anywhere: {}, node_name: {}}
    for name in sorted(values):
        if not name.startswith('qos_overrides.'):
            _insert(trees[anywhere], name, values[name])
        elif not (tyre and _default_qos(name, values)):
            _insert(trees[node_name], name, values[name])
    blocks = {key: {'ros__parameters': tree} for key, tree in trees.items() if tree}
    head = (f'# Parameters of {node_name} ("tyre-wave param dump"). "{anywhere}" holds all but the QoS\n'
            '# overrides, so the file starts or loads the same tyre in any namespace; QoS overrides that differ\n'
            "# from the node's defaults name this node's topics and stay in the block of its name.\n")
    return head + yaml.dump(blocks, default_flow_style=False, sort_keys=False) + '\n'


class _Client:
    """An AsyncParameterClient for one node, with blocking calls bounded by a timeout."""

    def __init__(self, ros: Any, node_name: str, timeout_s: float) -> None:
        from rclpy.parameter_client import AsyncParameterClient

        self.ros, self.node_name, self.timeout_s = ros, node_name, timeout_s
        self.client = AsyncParameterClient(ros.node, node_name)
        deadline = time.monotonic() + timeout_s
        if not ros.spin_until(lambda: self.client.services_are_ready(), deadline):
            raise CliError(f'no node {node_name} with parameter services within {timeout_s:g} s — is '
                           'tyre_wave_node running (same ROS_DOMAIN_ID, right --namespace)?')

    def _wait(self, future: Any, what: str) -> Any:
        if not self.ros.spin_until(future.done, time.monotonic() + self.timeout_s):
            raise CliError(f'{self.node_name} did not answer {what} within {self.timeout_s:g} s')
        return future.result()

    def _read(self, send: Callable[[], Any], what: str) -> Any:
        """Return the answer to a reading call, sent again while unanswered (ros/service_call.py says why)."""
        from ..ros.service_call import resend_until_answered

        answer = resend_until_answered(self.ros.executor, send, time.monotonic() + self.timeout_s)
        if answer is None:
            raise CliError(f'{self.node_name} did not answer {what} within {self.timeout_s:g} s')
        return answer

    def names(self) -> list[str]:
        return sorted(self._read(self.client.list_parameters, 'list_parameters').result.names)

    def values(self, names: Sequence[str]) -> dict[str, Any]:
        from rclpy.parameter import parameter_value_to_python

        response = self._read(lambda: self.client.get_parameters(list(names)), 'get_parameters')
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values, strict=True)}

    def descriptors(self, names: Sequence[str]) -> dict[str, Any]:
        response = self._read(lambda: self.client.describe_parameters(list(names)), 'describe_parameters')
        return {d.name: d for d in response.descriptors}

    def set_atomically(self, parameters: list[Any]) -> Any:
        return self._wait(self.client.set_parameters_atomically(parameters), 'set_parameters_atomically').result

    def set_each(self, parameters: list[Any]) -> list[Any]:
        return list(self._wait(self.client.set_parameters(parameters), 'set_parameters').results)


def _typed(name: str, value: Any, descriptor: Any) -> Any:
    """Return an rclpy Parameter of ``value`` in the node's declared type (an integer for a double is converted)."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    if descriptor is not None and descriptor.type == ParameterType.PARAMETER_DOUBLE and \
            isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    try:
        return Parameter(name, value=value)
    except TypeError as exc:
        raise CliError(f'parameter {name!r}: value {value!r} cannot be sent as a ROS parameter ({exc})') from None


def _declared(client: _Client, names: Sequence[str]) -> dict[str, Any]:
    known = set(client.names())
    unknown = [n for n in names if n not in known]
    if unknown:
        raise CliError(f'{client.node_name} has no parameter(s) {", ".join(map(repr, unknown))}; '
                       f'"tyre-wave param dump" lists them all')
    return client.descriptors(names)


def _cmd_get(args: argparse.Namespace) -> int:
    import yaml

    timeout = check_timeout(args.timeout)
    with ros_session('tyre_wave_cli_param') as ros:
        client = _Client(ros, _node_name(args), timeout)
        _declared(client, args.names)
        values = client.values(args.names)
    for name in args.names:
        sys.stdout.write(yaml.dump({name: values[name]}, default_flow_style=True, width=1 << 20).strip()[1:-1]
                         + '\n')
    return 0


def _parse_value(text: str) -> Any:
    """Parse a command-line value as ``ros2 param set`` does (YAML), with YAML 1.2 floats (``2.5e5``)."""
    import yaml

    from ..core.safe_files import yaml_loader

    try:
        return yaml.load(text, Loader=yaml_loader())  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError:
        return text


def _cmd_set(args: argparse.Namespace) -> int:
    timeout = check_timeout(args.timeout)
    pairs = args.assignments
    if len(pairs) % 2:
        raise CliError('give NAME VALUE pairs, e.g. "tyre-wave param set pressure_pa 250000"')
    changes = {pairs[i]: pairs[i + 1] for i in range(0, len(pairs), 2)}
    with ros_session('tyre_wave_cli_param') as ros:
        from rcl_interfaces.msg import ParameterType

        client = _Client(ros, _node_name(args), timeout)
        descriptors = _declared(client, list(changes))
        # A string parameter takes the text as it is ("a: b" stays a string); others are read as YAML.
        parameters = [_typed(n, v if descriptors[n].type == ParameterType.PARAMETER_STRING else _parse_value(v),
                             descriptors[n]) for n, v in changes.items()]
        result = client.set_atomically(parameters)
    if not result.successful:
        raise CliError(f'{_node_name(args)} refused {", ".join(changes)}: {result.reason}; nothing was changed')
    print(f'set {", ".join(changes)} on {_node_name(args)}')
    return 0


def _cmd_dump(args: argparse.Namespace) -> int:
    timeout = check_timeout(args.timeout)
    with ros_session('tyre_wave_cli_param') as ros:
        client = _Client(ros, _node_name(args), timeout)
        values = client.values(client.names())
    text = dump_text(_node_name(args), values)
    if args.output:
        try:
            with open(args.output, 'w', encoding='utf-8') as stream:
                stream.write(text)
        except OSError as exc:
            raise CliError(f'cannot write {args.output}: {exc.strerror}') from None
    else:
        sys.stdout.write(text)
    return 0


def _cmd_load(args: argparse.Namespace) -> int:
    from ..model.parameters import ParameterError
    from ..ros.params_file import file_assignments, read_params_file
    from ..ros.precedence import intended_values

    timeout = check_timeout(args.timeout)
    node_name = _node_name(args)
    try:
        params = read_params_file(args.file)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    chosen = intended_values(file_assignments(params), node_name, node_name.rpartition('/')[2])
    values: dict[str, Any] = {name: a.value for name, a in chosen.items()}
    if not values:
        raise CliError(f'{args.file} has no parameters for {node_name} (node keys: {", ".join(params.blocks)})')
    with ros_session('tyre_wave_cli_param') as ros:
        client = _Client(ros, node_name, timeout)
        descriptors = _declared(client, list(values))
        current = client.values(list(values))
        changed_read_only = [n for n in values if descriptors[n].read_only and values[n] != current[n]]
        if changed_read_only:
            raise CliError(f'{args.file}: read-only parameter(s) {", ".join(changed_read_only)} differ from the '
                           f'running node; restart it with this file (--params-file) instead; nothing was changed')
        parameters = [_typed(n, v, descriptors[n]) for n, v in values.items() if not descriptors[n].read_only]
        result = client.set_atomically(parameters)
    if not result.successful:
        raise CliError(f'{node_name} refused {args.file} as a whole: {result.reason}; nothing was changed')
    skipped = len(values) - len(parameters)
    print(f'loaded {len(parameters)} parameters from {args.file} into {node_name} atomically'
          + (f' ({skipped} read-only ones unchanged)' if skipped else ''))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``tyre-wave param`` with its verbs get, set, dump, load."""
    p = sub.add_parser(
        'param', help="get, set, dump or load a running tyre_wave_node's parameters (no ros2 CLI needed)",
        description="A running tyre_wave_node's parameters through its parameter services. load, and set with "
                    'several parameters, are atomic (SetParametersAtomically): the whole tyre or nothing.')
    verbs = p.add_subparsers(dest='verb', metavar='VERB', parser_class=type(p))
    verbs.required = True

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument('--namespace', default='', metavar='NS',
                       help='namespace of the node, e.g. /front_left (default: the root namespace)')
        q.add_argument('--node', default=NODE, metavar='NAME', help=f'node name (default: {NODE})')
        q.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S, metavar='S',
                       help=f'seconds to wait for the node and for each answer (default: {DEFAULT_TIMEOUT_S:g})')

    q = verbs.add_parser('get', help='print parameter values as NAME: VALUE')
    q.add_argument('names', nargs='+', metavar='NAME')
    common(q)
    q.set_defaults(handler=_cmd_get, ros_signals=True)
    q = verbs.add_parser('set', help='set parameters (several: atomically); an integer is accepted for a double',
                         description='Set NAME VALUE [NAME VALUE ...] in one SetParametersAtomically call; VALUE is '
                                     'YAML (250000, 2.5e5, true, free). The node checks the whole tyre.')
    q.add_argument('assignments', nargs='+', metavar='NAME VALUE')
    common(q)
    q.set_defaults(handler=_cmd_set, ros_signals=True)
    q = verbs.add_parser('dump', help='write every parameter as a params file that moves between namespaces',
                         description='Write every parameter as "ros2 param dump" does, but keyed "tyre_wave_node" '
                                     "(QoS overrides that differ from the node's defaults name its topics and stay "
                                     'keyed by its name): the file starts or loads the same tyre in any namespace '
                                     '(--params-file, param load, ros2 param load).')
    q.add_argument('--output', metavar='FILE', help='file to write (default: standard output)')
    common(q)
    q.set_defaults(handler=_cmd_dump, ros_signals=True)
    q = verbs.add_parser('load', help='apply a params file atomically (the whole tyre or nothing)')
    q.add_argument('file', metavar='FILE', help='ROS 2 params file (e.g. from "tyre-wave param dump")')
    common(q)
    q.set_defaults(handler=_cmd_load, ros_signals=True)
