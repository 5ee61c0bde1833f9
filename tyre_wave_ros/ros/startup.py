"""What both nodes' ``main`` share: signals, ``rclpy.init``, spinning, the clean shutdown and the exit codes.

A node executable exits :data:`EXIT_OK` on SIGINT or SIGTERM and after
``--help``, and :data:`EXIT_BAD_START` with one line ``<node>: error:
<reason>`` on stderr (no traceback) when the command line, a params file or a
parameter is refused: every such refusal is a
:class:`~tyre_wave_ros.model.parameters.ParameterError`.  The signal handling
is :class:`~tyre_wave_ros.process.shutdown_signals.ShutdownSignals`: a signal
before ``rclpy.init`` stops the start-up, one after it shuts rclpy down so
that ``spin`` returns, and once the node shuts down both are ignored, so the
clean-up (executor, node, rclpy) runs to the end.

:func:`node_main` is the whole ``main`` of a node: ``--help``, the checks of
:func:`~tyre_wave_ros.ros.params_file.prepare_command_line`, ``rclpy.init``
and :func:`run_node`.  :class:`CommandLineNode` is the base of both nodes: its
parameters have the values the command line means, and its parameter services
take back what ``ros2 param dump`` wrote.
"""

from __future__ import annotations

import array
import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.event_handler import EventHandler
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.waitable import Waitable

from ..model.parameters import ParameterError
from ..process.allocator import keep_freed_memory
from ..process.shutdown_signals import ShutdownSignals
from .executors import EventHandlerGroup
from .params_file import CommandLine, non_ros_arguments, prepare_command_line
from .precedence import intended_values, override_corrections

__all__ = ['EXIT_BAD_START', 'EXIT_OK', 'CommandLineNode', 'node_main', 'prepare_process', 'refusals_by_ros',
           'run_node', 'stderr_kept_on_success']

#: Exit code of a clean shutdown (a signal, or ``--help``).
EXIT_OK = 0
#: Exit code of a refused start: a bad command line, params file or parameter (one line on stderr).
EXIT_BAD_START = 2


def prepare_process() -> ShutdownSignals:
    """Install the shutdown signal handlers and keep freed memory for reuse; return the handlers.

    After ``rclpy.init`` a signal only shuts rclpy down: a KeyboardInterrupt raised then interrupted whatever
    bytecode ran next, e.g. a ``Future.__del__``, printed as "Exception ignored ... Traceback"
    (:mod:`~tyre_wave_ros.process.shutdown_signals`).  Large numpy temporaries are reused, not faulted in
    again on each call (:mod:`~tyre_wave_ros.process.allocator`).
    """
    signals = ShutdownSignals().install()
    keep_freed_memory()
    return signals


@contextlib.contextmanager
def stderr_kept_on_success() -> Iterator[None]:
    """Hold back what C code writes to stderr in the block; pass it on only if the block did not raise."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                sys.stderr.write(held.read().decode(errors='replace'))


@contextlib.contextmanager
def refusals_by_ros(signals: ShutdownSignals, user_path: Callable[[str], str]) -> Iterator[None]:
    """Turn rcl's refusal of the command line or of a name in the block into a ParameterError.

    A refusal after a signal is the shutdown cutting the start short (the node's next endpoint failed
    with "rcl node's context is invalid"): it becomes ``ExternalShutdownException``.  ``user_path``
    replaces temporary copies of params files in rcl's message by the user's paths.
    """
    try:
        yield
    except (rclpy_implementation.RCLError, rclpy.exceptions.NameValidationException) as exc:
        if signals.signalled.is_set():
            raise ExternalShutdownException() from None
        text = re.sub(r', at /\S+:\d+', '', str(exc)).replace('failed to initialize rcl: ', '').strip()
        raise ParameterError(f'ROS refused the command line: {user_path(text)}') from None


def run_node(program: str, signals: ShutdownSignals, start: Callable[[], Node],
             executor: Callable[[Node], Executor] | None = None,
             cut_short: Callable[[], bool] | None = None) -> int:
    """Start the node, spin it until shutdown, clean up; return the exit code.

    Parameters
    ----------
    program
        The executable's name, first word of the one-line error.
    signals
        The handlers of :func:`prepare_process`.
    start
        Initialises rclpy (then ``signals.initialised()``) and returns the node; a
        :class:`ParameterError` from it (or from a callback while spinning)
        ends the process with :data:`EXIT_BAD_START`.
    executor
        Returns the executor for the node (shut down before the node is
        destroyed, so running callbacks finish first); None: rclpy's global one.
    cut_short
        Whether an unexpected exception is the shutdown cutting work short (a
        publish or take on a finished context, a conversion interrupted inside
        rclpy's C++): then it is not raised.  Default: a signal arrived.
    """
    if cut_short is None:
        cut_short = signals.signalled.is_set
    node = spinner = None
    try:
        node = start()
        spinner = executor(node) if executor is not None else None
        rclpy.spin(node, executor=spinner)
    except ParameterError as exc:
        print(f'{program}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_START
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # While starting, only a signal cuts work short: before rclpy.init "not rclpy.ok()" holds as well, and
        # an error there (a params file PyYAML could not read) ended the process with exit code 0 and no word.
        if not (cut_short() if node is not None else signals.signalled.is_set()):
            raise
    finally:
        signals.ignore()                              # a second Ctrl-C must not interrupt the clean-up
        if spinner is not None:
            spinner.shutdown(timeout_sec=5.0)         # let running callbacks finish before the node goes
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


def node_main(program: str, argv: Sequence[str], usage_text: str, make_node: Callable[[CommandLine], Node],
              executor: Callable[[Node], Executor] | None = None,
              cut_short: Callable[[ShutdownSignals], bool] | None = None, rekey_bare_blocks: bool = False) -> int:
    """Run one node executable: ``--help``, the start-up checks, ``rclpy.init``, the node, until a signal.

    Both nodes start and fail alike: every refusal of the command line, of a
    params file (:func:`~tyre_wave_ros.ros.params_file.prepare_command_line`)
    or of rcl itself (:func:`refusals_by_ros`) is one line and
    :data:`EXIT_BAD_START`.

    Parameters
    ----------
    program
        The executable's name (messages, ``--help``, the temporary folder).
    argv
        The whole command line, program name first.
    usage_text
        What ``--help`` prints.
    make_node
        Builds the node from the checked command line (after ``rclpy.init``).
    executor, cut_short
        As for :func:`run_node`; ``cut_short`` is given the signal handlers.
    rekey_bare_blocks
        Hand rcl a ``/**``-keyed copy of a file whose only block is keyed by the bare node name.
    """
    argv = list(argv)
    if {'-h', '--help'} & set(non_ros_arguments(argv)):
        print(usage_text, end='')
        return EXIT_OK
    signals = prepare_process()

    def start(tmp: str) -> Node:
        command_line = prepare_command_line(argv, tmp, program, rekey_bare_blocks)
        with refusals_by_ros(signals, command_line.user_path):
            with stderr_kept_on_success():      # rcl logs its own "Failed to parse global arguments" line
                rclpy.init(args=command_line.argv)
            signals.initialised()
            return make_node(command_line)

    try:
        with tempfile.TemporaryDirectory(prefix=f'{program}_params_') as tmp:
            return run_node(program, signals, lambda: start(tmp), executor=executor,
                            cut_short=(lambda: cut_short(signals)) if cut_short is not None else None)
    except KeyboardInterrupt:
        return EXIT_OK                                # interrupted before or after rclpy


#: rclpy's parameter types as :data:`~tyre_wave_ros.ros.precedence.RCL_TYPES` names them.
_RCL_TYPE_NAMES = {Parameter.Type.BOOL: 'bool', Parameter.Type.INTEGER: 'integer', Parameter.Type.DOUBLE: 'double',
                   Parameter.Type.STRING: 'string', Parameter.Type.BYTE_ARRAY: 'byte_array',
                   Parameter.Type.BOOL_ARRAY: 'bool_array', Parameter.Type.INTEGER_ARRAY: 'integer_array',
                   Parameter.Type.DOUBLE_ARRAY: 'double_array', Parameter.Type.STRING_ARRAY: 'string_array'}
#: A number as ``str(float)`` writes it (``1e-07``, ``250000.0``, ``-2.5E+16``).
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?')


def _plain(value: Any) -> Any:
    """Return a parameter value comparable with ``==`` (arrays as lists)."""
    return list(value) if isinstance(value, array.array | tuple) else value


class CommandLineNode(Node):
    """An rclpy node whose parameters follow the checked command line and accept what ``ros2 param dump`` wrote.

    * Start: before the first parameter is declared (rclpy's ``use_sim_time``,
      in ``Node.__init__``), the overrides rclpy took from rcl are corrected
      to what the command line means
      (:func:`~tyre_wave_ros.ros.precedence.override_corrections`: the last
      value given wins whatever its type, and with ``bare_blocks`` a block
      keyed by the bare node name reaches the node in any namespace).
      :attr:`parameter_origins` says where each value came from.
    * Run time: ``ros2 param load`` sends each value of a file as
      ``str(value)`` read as YAML 1.1, so a double dumped as ``1.0e-07``
      arrives as the string ``'1e-07'``; a string that is a number, for a
      double parameter, is taken as that double.  A read-only parameter set to
      the value it has succeeds and changes nothing (a dump names every
      read-only parameter; rclpy refused each, so loading a node's own dump
      back printed a refusal per read-only parameter).
    """

    def __init__(self, node_name: str, command_line: CommandLine | None = None, bare_blocks: bool = False,
                 **kwargs: Any) -> None:
        """Create the node; ``command_line`` is what ``rclpy.init`` was given (None: rclpy's overrides as they are)."""
        self._command_line = command_line
        self._bare_node_name = node_name if bare_blocks else None
        self._overrides_checked = False
        #: Parameter name -> where its value came from (``params file X``, ``the command line (-p NAME)``).
        self.parameter_origins: dict[str, str] = {}
        self._event_group: EventHandlerGroup | None = None     # made by the first event handler (rclpy's own)
        super().__init__(node_name, **kwargs)

    # -- QoS event handlers: one waitable (:class:`~tyre_wave_ros.ros.executors.EventHandlerGroup`) --
    def add_waitable(self, waitable: Waitable) -> None:
        """Add ``waitable``; an event handler joins the node's group of event handlers instead."""
        if not isinstance(waitable, EventHandler):
            super().add_waitable(waitable)
            return
        if self._event_group is None:
            self._event_group = EventHandlerGroup(self.default_callback_group)
            super().add_waitable(self._event_group)
        self._event_group.handlers.append(waitable)
        self._wake_executor()

    def remove_waitable(self, waitable: Waitable) -> None:
        """Remove ``waitable`` (an event handler from the group)."""
        group = self._event_group
        if group is not None and waitable in group.handlers:
            group.handlers.remove(waitable)
            self._wake_executor()
            return
        super().remove_waitable(waitable)

    def _ungroup(self, handlers: list[EventHandler]) -> None:
        """Give ``handlers`` back to rclpy's list, where its ``destroy_*`` looks for them."""
        group = self._event_group
        for handler in handlers:
            if group is not None and handler in group.handlers:
                group.handlers.remove(handler)
                super().add_waitable(handler)

    def destroy_publisher(self, publisher: Publisher) -> bool:
        """Destroy ``publisher`` and its event handlers, as rclpy does."""
        if publisher in self.publishers:
            self._ungroup(publisher.event_handlers)
        return super().destroy_publisher(publisher)

    def destroy_subscription(self, subscription: Subscription) -> bool:
        """Destroy ``subscription`` and its event handlers, as rclpy does."""
        if subscription in self.subscriptions:
            self._ungroup(subscription.event_handlers)
        return super().destroy_subscription(subscription)

    def declare_parameters(self, namespace: str, parameters: Any, ignore_override: bool = False) -> Any:
        """Declare as rclpy does; the first call first corrects the overrides (see the class docstring)."""
        if not self._overrides_checked:
            self._overrides_checked = True
            self._correct_overrides()
        return super().declare_parameters(namespace, parameters, ignore_override)

    def _correct_overrides(self) -> None:
        if self._command_line is None:
            return
        name, assignments = self.get_fully_qualified_name(), self._command_line.assignments
        actual = {n: (_RCL_TYPE_NAMES.get(p.type_, ''), _plain(p.value)) for n, p in self._parameter_overrides.items()}
        for parameter, wanted in override_corrections(assignments, name, actual, self._bare_node_name).items():
            self._parameter_overrides[parameter] = Parameter(parameter, value=wanted.value)
        self.parameter_origins = {n: a.source for n, a in
                                  intended_values(assignments, name, self._bare_node_name).items()}

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters as rclpy does, after the run-time conversions of the class docstring."""
        parameters = [self._as_declared_type(p) for p in parameter_list]
        changing = [p for p in parameters if not self._unchanged_read_only(p)]
        if parameters and not changing:
            return SetParametersResult(successful=True, reason='read-only and unchanged: '
                                       f'{", ".join(p.name for p in parameters)}; nothing to set')
        return super().set_parameters_atomically(changing)

    def _as_declared_type(self, p: Parameter) -> Parameter:
        if p.type_ != Parameter.Type.STRING or not self.has_parameter(p.name) or not _NUMBER.fullmatch(p.value):
            return p
        descriptor = self.describe_parameter(p.name)
        if descriptor.dynamic_typing or descriptor.type != ParameterType.PARAMETER_DOUBLE:
            return p
        return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))

    def _unchanged_read_only(self, p: Parameter) -> bool:
        if not self.has_parameter(p.name) or not self.describe_parameter(p.name).read_only:
            return False
        current = self.get_parameter(p.name)
        return bool(p.type_ == current.type_ and _plain(p.value) == _plain(current.value))
