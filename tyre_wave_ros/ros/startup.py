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
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node

from ..model.parameters import ParameterError
from ..process.allocator import keep_freed_memory
from ..process.shutdown_signals import ShutdownSignals

__all__ = ['EXIT_BAD_START', 'EXIT_OK', 'prepare_process', 'refusals_by_ros', 'run_node',
           'stderr_kept_on_success']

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
        if not cut_short():
            raise
    finally:
        signals.ignore()                              # a second Ctrl-C must not interrupt the clean-up
        if spinner is not None:
            spinner.shutdown(timeout_sec=5.0)         # let running callbacks finish before the node goes
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK
