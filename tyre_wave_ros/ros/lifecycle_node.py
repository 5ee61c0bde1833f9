"""``tyre_wave_lifecycle_node``: the tyre node as a ROS 2 managed (lifecycle) node.

Everything the node offers is :class:`~tyre_wave_ros.ros.tyre_node.TyreWaveNode`'s
(same name ``tyre_wave_node``, service, topics, parameters, diagnostics, params
files); only when it serves follows the lifecycle states, driven through the
lifecycle services rclpy's :class:`rclpy.lifecycle.Node` offers
(``<node>/change_state``, ``get_state``, ``get_available_transitions``, ...;
``ros2 lifecycle get/set/list``):

* constructed ``unconfigured``: the command line and params files are checked
  (a bad one still ends the process with one line and exit code 2), nothing
  is declared or served yet;
* ``configure``: declares the parameters, loads and validates the tyre, creates
  the service, the topics (lifecycle publishers) and diagnostics; a refused
  tyre or setting is a FAILURE, logged with the reason, and the node stays
  ``unconfigured`` with nothing created;
* ``activate``: the service answers and the hub force outputs are published;
* ``deactivate``: the service answers ``success=false`` with the message
  ``inactive``, and input spectra give no output;
* ``cleanup``: destroys the service, the topics, diagnostics and the surrogate
  worker (the parameters keep their values for the next ``configure``);
* ``shutdown``: releases the same, then ends the process with exit code 0.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
import rclpy.lifecycle
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher

from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples, DisplacementSpectrum
from tyre_wave_interfaces.srv import GetDynamicStiffness

from ..model.parameters import NODE_NAME, PARAMETER_SPECS, ParameterError, TyreParameters
from .duplicate_name import DuplicateNames, instance_text
from .executors import executor_for
from .params_file import CommandLine, usage
from .settings import NODE_SETTINGS
from .startup import CommandLineNode, node_main
from .tyre_node import TyreWaveNode
from .tyre_parameters import declare_parameters, tyre_values

__all__ = ['EXECUTABLE', 'INACTIVE_MESSAGE', 'TyreWaveLifecycleNode', 'main']

#: The executable's name (messages, ``--help``).
EXECUTABLE = 'tyre_wave_lifecycle_node'
#: The service's answer while the node is not active.
INACTIVE_MESSAGE = 'inactive'
#: Seconds between the ``shutdown`` transition's answer and the end of the process.
EXIT_DELAY_S = 0.2


class TyreWaveLifecycleNode(TyreWaveNode, rclpy.lifecycle.Node):
    """The tyre node whose configuration and serving follow the lifecycle transitions (see the module docstring)."""

    def __init__(self, command_line: CommandLine | None = None, **kwargs: Any) -> None:
        """Create the unconfigured node: check that the params files reach it; declare nothing yet.

        Raises
        ------
        ParameterError
            A params file has no block that reaches this node.
        """
        # TyreWaveNode.__init__ would load and serve at once: here that is the configure transition.
        CommandLineNode.__init__(self, NODE_NAME, command_line, bare_blocks=True, **kwargs)
        self._guard_change_state()
        self._construction = time.monotonic()
        self._instance = instance_text()      # who started first, if two nodes with one name meet
        self._prepare(command_line)
        self._active = False
        self._serving = False
        self._refusal = ''

    def _guard_change_state(self) -> None:
        """Answer a transition not available in the current state ``success=false``, with a warning, as rclcpp does.

        rclpy's ``change_state`` callback raises ``RCLError`` for such a transition
        id (a second ``configure``, two managers racing), which ends the process.
        """
        service = self._service_change_state
        change = service.callback

        def guarded(request: Any, response: Any) -> Any:
            transition = request.transition
            available = self._state_machine.available_transitions      # (id, label, start id, start label, ...)
            if not any((t[1] == transition.label) if transition.label else (t[0] == transition.id)
                       for t in available):
                asked = f'{transition.label!r}' if transition.label else f'id {transition.id}'
                state = self._state_machine.current_state[1]
                allowed = ', '.join(f'{t[1]} ({t[0]})' for t in available) or 'none'
                self.get_logger().warning(f'change_state: transition {asked} is not available in state {state!r} '
                                          f'(available: {allowed}); refused, the node stays {state}')
                response.success = False
                return response
            return change(request, response)

        service.callback = guarded

    def executor_threads(self) -> int:
        """Return ``executor_threads`` as the command line gives it (checked at configure; 1 if unusable)."""
        setting = NODE_SETTINGS['executor_threads']
        override = self._parameter_overrides.get('executor_threads')
        value = override.value if override is not None else setting.default
        return value if isinstance(value, int) and 1 <= value <= 8 else int(setting.default)

    def _output_publisher(self, msg_type: type, topic: str, qos: Any, **kwargs: Any) -> Publisher:
        """Create a lifecycle publisher: it publishes only while the node is active."""
        return self.create_lifecycle_publisher(msg_type, topic, qos, **kwargs)

    # -- transitions --
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Declare the parameters (once), load and validate the tyre, create every endpoint; FAILURE with the reason."""
        try:
            self._tyre = self._load_tyre()
            self._load_settings()
            if not hasattr(self, '_names'):
                self._names = DuplicateNames(self, self._instance, self._status_name())
                self._names.watch(self._construction)       # in the background, while serving
            self._serving = True
            self._serve()
        except ParameterError as exc:
            self._release()
            self.get_logger().error(f'configure refused: {exc}; the node stays unconfigured')
            return TransitionCallbackReturn.FAILURE
        return super().on_configure(state)

    def _load_tyre(self) -> TyreParameters:
        """Return the tyre of the parameters: declared from the overrides the first time, their values later."""
        if self._refusal:
            raise ParameterError(self._refusal)
        names = [spec.name for spec in PARAMETER_SPECS] + list(NODE_SETTINGS)
        declared = [name for name in names if self.has_parameter(name)]
        if not declared:
            try:
                return declare_parameters(self, self._parameter_overrides, self._sources)
            except ParameterError as exc:
                if len([name for name in names if self.has_parameter(name)]) < len(names):
                    # Declared half-way: the command line's values are refused for good (restart with a fixed file).
                    self._refusal = f'{exc} (restart the node with a corrected file)'
                raise
        try:
            return TyreParameters.from_flat(tyre_values(self))
        except ParameterError as exc:
            raise ParameterError(f'{self._sources.text()}: {exc}') from None

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Answer the service and publish the outputs from now on."""
        self._active = True
        self.get_logger().info(f'active: {self._service.service_name} answers, {self._publisher.topic_name} and '
                               f'{self._psd_publisher.topic_name} publish')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the output: the service answers success=false "inactive", spectra give no output."""
        self._active = False
        self.get_logger().info(f'inactive: {self._service.service_name} answers success=false '
                               f'"{INACTIVE_MESSAGE}", no output')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the endpoints, diagnostics, caches and the surrogate worker (parameters keep their values)."""
        self._release()
        self.get_logger().info('cleaned up: no service, topics or diagnostics until the next configure')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything, then end the process (exit code 0) once the transition has been answered."""
        self._active = False
        self._release()
        self.get_logger().info('shut down; exiting')
        exit_timer = None

        def exit_process() -> None:
            if exit_timer is not None:
                exit_timer.cancel()
            rclpy.try_shutdown(context=self.context)

        exit_timer = self.create_timer(EXIT_DELAY_S, exit_process)
        return super().on_shutdown(state)

    def destroy_lifecycle_publisher(self, publisher: Any) -> bool:
        """Destroy a lifecycle publisher and its event handlers.

        rclpy's version calls ``Node.destroy_publisher`` itself, past
        :meth:`CommandLineNode.destroy_publisher`, which first gives the
        handlers back from the node's event-handler group (rclpy looks for them in its own list).
        """
        if publisher in self.publishers:
            self._ungroup(publisher.event_handlers)
        return bool(super().destroy_lifecycle_publisher(publisher))

    def _release(self) -> None:
        """Destroy whatever configure created (any part may be missing after a refused configure)."""
        self._active = False
        if not self._serving:
            return
        self._serving = False
        if self._validate_parameters in self._on_set_parameters_callbacks:
            self.remove_on_set_parameters_callback(self._validate_parameters)
        if self._apply_parameters in self._post_set_parameters_callbacks:
            self.remove_post_set_parameters_callback(self._apply_parameters)
        for attribute, destroy in (('_diagnostics_timer', self.destroy_timer),
                                   ('_diagnostics', self.destroy_publisher),
                                   ('_publisher', self.destroy_lifecycle_publisher),
                                   ('_psd_publisher', self.destroy_lifecycle_publisher),
                                   ('_subscription', self.destroy_subscription),
                                   ('_psd_subscription', self.destroy_subscription),
                                   ('_samples_publisher', self.destroy_lifecycle_publisher),
                                   ('_samples_subscription', self.destroy_subscription)):
            entity = self.__dict__.pop(attribute, None)
            if entity is not None:
                destroy(entity)
        requests = self.__dict__.pop('_requests', None)
        if requests is not None:
            requests.close(self)
        service = self.__dict__.pop('_service', None)
        if service is not None:
            self.destroy_service(service)
        surrogates = self.__dict__.pop('_surrogates', None)
        if surrogates is not None:
            surrogates.close()
        time_domain = self.__dict__.pop('_time_domain', None)
        if time_domain is not None:
            time_domain.close()
        if self.has_parameter('cache_size'):
            with self._lock:
                self._new_caches()

    # -- serving only while active --
    def _on_get_dynamic_stiffness(self, request: GetDynamicStiffness.Request,
                                  response: GetDynamicStiffness.Response) -> GetDynamicStiffness.Response:
        """Answer as the tyre node does while active; otherwise success=false with the message "inactive"."""
        if not self._active:
            response.success = False
            response.message = INACTIVE_MESSAGE
            return response
        return super()._on_get_dynamic_stiffness(request, response)

    def _on_spectrum(self, msg: DisplacementSpectrum, message_info: dict[str, Any]) -> None:
        """Process a spectrum only while active (inactive: no output, as a lifecycle publisher would drop it)."""
        if self._active:
            super()._on_spectrum(msg, message_info)

    def _on_psd(self, msg: DisplacementPsd) -> None:
        """Process a PSD only while active."""
        if self._active:
            super()._on_psd(msg)

    def _on_samples(self, msg: DisplacementSamples) -> None:
        """Queue a chunk of samples only while active."""
        if self._active:
            super()._on_samples(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Run the managed node until SIGINT, SIGTERM or the shutdown transition; exit 0, or 2 on a bad command line."""
    return node_main(EXECUTABLE, sys.argv if args is None else args,
                     usage(EXECUTABLE, summary='The tyre wave model as a ROS 2 managed (lifecycle) node '
                           'tyre_wave_node: configure, activate, deactivate, cleanup, shutdown through its '
                           'lifecycle services (ros2 lifecycle set); serves as tyre_wave_node while active.'),
                     TyreWaveLifecycleNode,
                     executor=lambda node: executor_for(node.executor_threads()),
                     cut_short=lambda signals: signals.signalled.is_set() or not rclpy.ok(), rekey_bare_blocks=True)


if __name__ == '__main__':
    sys.exit(main())
