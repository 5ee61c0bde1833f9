"""ROS client subcommands of ``tyre-wave``: ``call-stiffness`` and ``send-spectrum``.

Both talk to a running ``tyre_wave_node`` over DDS (same ``ROS_DOMAIN_ID``).
``rclpy`` and the interfaces are imported inside the handlers only, so the
ROS-free subcommands start without them.  Every expected failure is a
:class:`~tyre_wave_ros.cli.arguments.CliError`: one line on stderr, exit code 2.

The CSV of ``send-spectrum`` has a header row naming the columns
``frequency_hz,real_m,imag_m`` (any order; other columns are ignored), one
row per frequency; blank lines and lines starting with ``#`` are skipped.
``frequency_hz`` in Hz (0 or 1e-6 to 1e6 Hz), ``real_m`` and ``imag_m`` the complex
radial belt displacement at the contact-patch centre in metres, positive into
the tyre, time convention ``exp(+j omega t)``.  Example:
``docs/example_displacement_spectrum.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..model.quantities import FREQUENCY_RANGE_TEXT, frequency_allowed
from ..ros.conversions import HUB_FORCE_FIELDS, SpectrumError, displacement_from_msg
from .arguments import CliError
from .model import FREQUENCIES_HELP, LOG_RANGE_HELP, format_values, frequencies_from_args
from .ros_session import DEFAULT_TIMEOUT_S, check_timeout, interfaces, qualified_name, ros_session

__all__ = ['CSV_COLUMNS', 'read_spectrum_csv', 'register']

CSV_COLUMNS = ('frequency_hz', 'real_m', 'imag_m')
SERVICE = 'get_dynamic_stiffness'
INPUT_TOPIC = 'contact_patch/displacement_spectrum'
OUTPUT_TOPIC = 'hub/force_spectrum'
#: Seconds without an answer after which send-spectrum publishes its spectrum again (discovery race).
RESEND_S = 1.0


def read_spectrum_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(frequency_hz, displacement_m)`` from a CSV file, validated as the node would.

    Raises
    ------
    CliError
        Unreadable file, missing column, a value that is not a number, or a
        spectrum the node would reject; the message names the file and line.
    """
    from ..core.safe_files import InputFileError, read_text_file

    try:
        text = read_text_file(path, 'spectrum CSV')
    except InputFileError as exc:
        raise CliError(str(exc)) from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip() and
             not line.lstrip().startswith('#')]
    if not lines:
        raise CliError(f'{path}: no header row; expected the columns {",".join(CSV_COLUMNS)}')
    rows = list(csv.reader(line for _, line in lines))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise CliError(f'{path}:{lines[0][0]}: missing column(s) {", ".join(missing)}; the header must name '
                       f'{",".join(CSV_COLUMNS)} (found {",".join(header)})')
    index = [header.index(c) for c in CSV_COLUMNS]
    values = np.empty((len(rows) - 1, 3))
    for r, (row, (lineno, _)) in enumerate(zip(rows[1:], lines[1:], strict=True)):
        for c, i in enumerate(index):
            try:
                values[r, c] = float(row[i])
            except (IndexError, ValueError):
                cell = row[i].strip() if i < len(row) else ''
                raise CliError(f'{path}:{lineno}: {CSV_COLUMNS[c]} {cell!r} is not a number') from None
    if not len(values):
        raise CliError(f'{path}: no data rows after the header; give one row per frequency')
    f = values[:, 0]
    for c, bad in ((0, ~frequency_allowed(f)), (1, ~np.isfinite(values[:, 1])), (2, ~np.isfinite(values[:, 2]))):
        if bad.any():
            r = int(np.argmax(bad))
            rule = FREQUENCY_RANGE_TEXT if c == 0 else 'finite, in metres'
            raise CliError(f'{path}:{lines[r + 1][0]}: {CSV_COLUMNS[c]} = {float(values[r, c])!r} is not allowed; '
                           f'it must be {rule}')
    msg = SimpleNamespace(frequencies_hz=f, displacement_m=SimpleNamespace(real=values[:, 1], imag=values[:, 2]))
    try:
        return displacement_from_msg(msg)      # the node's own rule, as a last guard
    except SpectrumError as exc:
        raise CliError(f'{path}: {exc}') from None


def _cmd_call_stiffness(args: argparse.Namespace) -> int:
    timeout = check_timeout(args.timeout)
    f = frequencies_from_args(args)
    service = qualified_name(args.namespace, args.service)
    iface = interfaces()
    with ros_session('tyre_wave_cli_call') as ros:
        from ..ros.qos import service_qos
        from ..ros.settings import SERVICE_QUEUE_DEPTH

        # Fast DDS hands every client every answer; rclpy's default depth of 10 loses this one's among many.
        client = ros.node.create_client(iface.srv.GetDynamicStiffness, service,
                                        qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
        if not ros.spin_until(client.service_is_ready, time.monotonic() + timeout):
            raise CliError(f'no node offers {service} within {timeout:g} s — is tyre_wave_node running '
                           '(same ROS_DOMAIN_ID, right --namespace)?')
        from ..ros.service_call import call_until_answered

        request = iface.srv.GetDynamicStiffness.Request(frequencies_hz=f.tolist(), quantity=args.quantity)
        response = call_until_answered(ros.executor, client, request, time.monotonic() + timeout)
        if response is None:
            raise CliError(f'{service} did not answer within {timeout:g} s')
    if not response.success:
        raise CliError(f'{service}: {response.message}')
    from ..ros.conversions import complex_from_msg

    values = complex_from_msg(response.value, 'value')
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        raise CliError(f'{service} answered a non-finite value: {args.quantity}[{i}] = {complex(values[i])}; no result')
    format_values(np.asarray(response.frequencies_hz, dtype=float), values, response.unit, args.format, sys.stdout)
    return 0


def _cmd_send_spectrum(args: argparse.Namespace) -> int:
    timeout = check_timeout(args.timeout)
    f, x = read_spectrum_csv(args.csv)
    input_topic = qualified_name(args.namespace, args.topic)
    output_topic = qualified_name(args.namespace, args.answer_topic)
    frame_id = args.frame_id if args.frame_id is not None else (args.namespace.strip('/') or 'tyre_wave_cli')
    iface = interfaces()
    with ros_session('tyre_wave_cli_send') as ros:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from ..ros.conversions import fill_displacement

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        answers: list[Any] = []
        pub = ros.node.create_publisher(iface.msg.DisplacementSpectrum, input_topic, qos)
        ros.node.create_subscription(iface.msg.HubForceSpectrum, output_topic, answers.append, qos)
        matched = ros.spin_until(lambda: pub.get_subscription_count() > 0, time.monotonic() + timeout)
        if not matched:
            raise CliError(f'no node subscribes to {input_topic} within {timeout:g} s — is tyre_wave_node running '
                           '(same ROS_DOMAIN_ID, right --namespace)?')
        msg = fill_displacement(iface.msg.DisplacementSpectrum(), f, x)
        msg.header.stamp = ros.node.get_clock().now().to_msg()
        msg.header.frame_id = frame_id

        def mine() -> bool:
            return any(a.header.stamp == msg.header.stamp and a.header.frame_id == frame_id for a in answers)

        deadline = time.monotonic() + timeout
        while not mine() and time.monotonic() < deadline:
            # Publishing again (same stamp) covers the node not having matched our subscription yet.
            pub.publish(msg)
            ros.spin_until(mine, min(deadline, time.monotonic() + RESEND_S))
        if not mine():
            raise CliError(f'no hub force on {output_topic} within {timeout:g} s (the node publishes nothing for a '
                           'spectrum it rejects: see its log or /diagnostics)')
        answer = next(a for a in answers if a.header.stamp == msg.header.stamp and a.header.frame_id == frame_id)
    _print_hub_force(answer, args.component, args.format)
    return 0


def check_finite_answer(frequency_hz: np.ndarray, forces: dict[str, np.ndarray]) -> None:
    """Raise :class:`CliError` if any hub-force component the node answered is not finite.

    A non-finite force is no answer (an overflow for a huge displacement, or a
    model failure): it is reported with the component and frequency, never printed.
    """
    for name, values in forces.items():
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise CliError(f'the node answered a non-finite hub force: {name}[{i}] = {complex(values[i])} at '
                           f'{frequency_hz[i]:g} Hz (is the displacement spectrum far too large?); no result')


def _print_hub_force(msg: Any, component: str, fmt: str) -> None:
    from ..ros.conversions import hub_force_from_msg

    try:
        f, forces = hub_force_from_msg(msg)
    except SpectrumError as exc:
        raise CliError(f'malformed answer from the node: {exc}') from None
    check_finite_answer(f, forces)
    fields = [name for name, _ in HUB_FORCE_FIELDS] if component == 'all' else [component]
    if fmt == 'json' and len(fields) > 1:
        json.dump({'frame_id': msg.header.frame_id, 'stamp': [msg.header.stamp.sec, msg.header.stamp.nanosec],
                   'frequencies_hz': f.tolist(), 'unit': 'N',
                   'components': {n: {'real': forces[n].real.tolist(), 'imag': forces[n].imag.tolist()}
                                  for n in fields}}, sys.stdout)
        sys.stdout.write('\n')
        return
    for name in fields:
        if len(fields) > 1:
            sys.stdout.write(f'# {name}\n')
        format_values(f, forces[name], 'N', fmt, sys.stdout)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ROS client subcommands to ``tyre-wave``."""
    ns_help = 'namespace of the node, e.g. /front_left (default: the root namespace)'
    timeout_help = (f'seconds to wait for the node to appear, and again for its answer (default: '
                    f'{DEFAULT_TIMEOUT_S:g})')

    p = sub.add_parser(
        'call-stiffness', help="call a running tyre_wave_node's get_dynamic_stiffness service and print the answer",
        description='Ask a running tyre_wave_node for one model quantity at the given frequencies (the service '
                    'NS/get_dynamic_stiffness) and print it as "tyre-wave stiffness" does. The node uses the tyre '
                    'in force there (its params file and later parameter changes).')
    p.add_argument('--quantity', required=True, metavar='NAME',
                   help='quantity name, as listed by "tyre-wave stiffness --help"')
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--frequencies-hz', nargs='+', type=float, metavar='F', help=FREQUENCIES_HELP)
    g.add_argument('--log-range', nargs=3, type=float, metavar=('START', 'STOP', 'COUNT'), help=LOG_RANGE_HELP)
    p.add_argument('--namespace', default='', metavar='NS', help=ns_help)
    p.add_argument('--service', default=SERVICE, metavar='NAME',
                   help=f'service name, relative to --namespace or absolute, for a node started with -r '
                        f'{SERVICE}:=NAME (default: {SERVICE})')
    p.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S, metavar='S', help=timeout_help)
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format (default: table); json has keys frequencies_hz, real, imag, unit')
    p.set_defaults(handler=_cmd_call_stiffness, ros_signals=True)

    components = [name for name, _ in HUB_FORCE_FIELDS]
    p = sub.add_parser(
        'send-spectrum', help='publish a displacement spectrum from a CSV file to a running tyre_wave_node and '
                              'print the hub force it answers',
        description='Publish one DisplacementSpectrum read from a CSV file on NS/contact_patch/displacement_spectrum '
                    '(stamped now), wait for the HubForceSpectrum with the same stamp on NS/hub/force_spectrum, '
                    'and print it.',
        epilog='CSV: a header row naming the columns frequency_hz,real_m,imag_m (any order, other columns '
               'ignored), then one row per frequency; lines starting with # are skipped. frequency_hz in Hz '
               '(0 or 1e-6 to 1e6 Hz); real_m, imag_m: complex radial belt displacement at the contact-patch centre, '
               'metres, positive into the tyre. Example: docs/example_displacement_spectrum.csv.')
    p.add_argument('--csv', required=True, metavar='FILE', help='displacement spectrum (columns above)')
    p.add_argument('--namespace', default='', metavar='NS', help=ns_help)
    p.add_argument('--topic', default=INPUT_TOPIC, metavar='NAME',
                   help=f'displacement spectrum topic, relative to --namespace or absolute (default: {INPUT_TOPIC})')
    p.add_argument('--answer-topic', default=OUTPUT_TOPIC, metavar='NAME',
                   help=f'hub force topic to wait on, relative to --namespace or absolute (default: {OUTPUT_TOPIC})')
    p.add_argument('--frame-id', metavar='ID', help='header.frame_id (default: the namespace, or tyre_wave_cli)')
    p.add_argument('--component', choices=[*components, 'all'], default='total_n',
                   help='hub force component to print (default: total_n)')
    p.add_argument('--timeout', type=float, default=DEFAULT_TIMEOUT_S, metavar='S', help=timeout_help)
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format (default: table); with --component all, json is one object with every '
                        'component')
    p.set_defaults(handler=_cmd_send_spectrum, ros_signals=True)
