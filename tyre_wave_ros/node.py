"""``tyre_wave_node``: the ROS 2 adapter over the tyre model library.

Offers, relative to the node's namespace:

* service ``get_dynamic_stiffness`` (``tyre_wave_interfaces/srv/GetDynamicStiffness``):
  any quantity of :mod:`tyre_wave_ros.model.quantities` at the requested
  frequencies, in request order;
* one ROS parameter per tyre parameter of the schema
  (:data:`tyre_wave_ros.model.parameters.PARAMETER_SPECS`), each with a
  descriptor giving its unit and range; an update is validated as a whole tyre
  and applied atomically, or rejected with a reason and nothing changed.

It adds no physics: every number comes from the model library.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from tyre_wave_interfaces.srv import GetDynamicStiffness

from .conversions import fill_complex, to_field
from .model import quantities
from .model.parameters import NODE_NAME, PARAMETER_SPECS, ParameterError, ParameterSpec, TyreParameters

__all__ = ['TyreWaveNode', 'main']

SERVICE_NAME = 'get_dynamic_stiffness'

#: Node settings that are not tyre parameters: name -> (default, description, min, max).
NODE_SETTINGS: dict[str, tuple[int, str, int, int]] = {
    'max_frequencies': (65536, 'Largest number of frequencies accepted in one service request.', 1, 10_000_000),
}


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    unit = '' if spec.unit in ('', '-') else f' [{spec.unit}]'
    d = ParameterDescriptor(name=spec.name, description=f'{spec.description}{unit} Allowed: {spec.range_text()}.')
    if spec.kind is float and spec.minimum is not None and spec.maximum is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum), to_value=float(spec.maximum),
                                                     step=0.0)]
    elif spec.kind is int and spec.minimum is not None and spec.maximum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return d


class TyreWaveNode(Node):
    """The tyre model behind a service, with validated, atomically applied parameters."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare every parameter, build the tyre from them, and create the service.

        Raises
        ------
        ParameterError
            A parameter from the params file is unknown, of the wrong type or
            invalid; the message names it.
        """
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.Lock()
        self._check_overrides()
        for spec in PARAMETER_SPECS:
            self._declare(spec.name, spec.default, _descriptor(spec))
        for name, (default, description, lo, hi) in NODE_SETTINGS.items():
            self._declare(name, default, ParameterDescriptor(
                name=name, description=description, integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)]))
        self._tyre = TyreParameters.from_flat(self._tyre_values())
        self._max_frequencies = int(self.get_parameter('max_frequencies').value)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._service = self.create_service(GetDynamicStiffness, SERVICE_NAME, self._on_get_dynamic_stiffness)
        self.get_logger().info(
            f'loaded tyre {self._tyre.summary()}; service {self.qualified_name(SERVICE_NAME)} '
            f'(GetDynamicStiffness, {len(quantities.names())} quantities)')

    def qualified_name(self, relative: str) -> str:
        """Return ``relative`` resolved in this node's namespace, e.g. ``/front_left/get_dynamic_stiffness``."""
        return f'{self.get_namespace().rstrip("/")}/{relative}'

    # -- parameters --
    def _check_overrides(self) -> None:
        known = {s.name for s in PARAMETER_SPECS} | set(NODE_SETTINGS) | {'use_sim_time'}
        unknown = sorted(set(self._parameter_overrides) - known)
        if unknown:
            raise ParameterError(f'unknown parameter(s) {", ".join(map(repr, unknown))} for {NODE_NAME}; '
                                 'run "tyre-wave params" for the list of known parameters')

    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> None:
        override = self._parameter_overrides.get(name)
        if override is not None and isinstance(default, float) and override.type_ == Parameter.Type.INTEGER:
            # A params file may write 200000 for a double; accept it as ROS users expect.
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        try:
            self.declare_parameter(name, default, descriptor)
        except (rclpy.exceptions.InvalidParameterTypeException,
                rclpy.exceptions.InvalidParameterValueException) as exc:
            spec = next((s for s in PARAMETER_SPECS if s.name == name), None)
            allowed = spec.range_text() if spec else 'see "tyre-wave params"'
            value = override.value if override is not None else default
            raise ParameterError(f'parameter {name!r}: value {value!r} is not allowed; expected {allowed} '
                                 f'({type(exc).__name__})') from None

    def _tyre_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {s.name: self.get_parameter(s.name).value for s in PARAMETER_SPECS}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        return values

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the whole resulting tyre is valid (nothing half-applied)."""
        try:
            for p in params:
                if p.name in NODE_SETTINGS:
                    continue
                spec = next((s for s in PARAMETER_SPECS if s.name == p.name), None)
                if spec is None:
                    continue  # use_sim_time and other built-ins
                spec.check(p.value)
            TyreParameters.from_flat(self._tyre_values(params))
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        tyre = TyreParameters.from_flat(self._tyre_values())
        with self._lock:
            self._tyre = tyre
            self._max_frequencies = int(self.get_parameter('max_frequencies').value)
        self.get_logger().info(f'parameters {", ".join(p.name for p in params)} changed; tyre now {tyre.summary()}')

    @property
    def tyre(self) -> TyreParameters:
        """The tyre in force (an immutable snapshot)."""
        with self._lock:
            return self._tyre

    # -- service --
    def _on_get_dynamic_stiffness(self, request: GetDynamicStiffness.Request,
                                  response: GetDynamicStiffness.Response) -> GetDynamicStiffness.Response:
        """Answer one request; never raises (errors come back as success=false)."""
        with self._lock:
            tyre, max_count = self._tyre, self._max_frequencies
        try:
            values, unit = quantities.evaluate(request.quantity, tyre, request.frequencies_hz, max_count)
        except quantities.QuantityError as exc:
            response.success = False
            response.message = str(exc)
            return response
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(f'{SERVICE_NAME}: {request.quantity!r} failed: {exc!r}')
            response.success = False
            response.message = f'internal error evaluating {request.quantity!r}: {exc}'
            return response
        if not np.isfinite(values).all():
            self.get_logger().warning(f'{SERVICE_NAME}: {request.quantity!r} has non-finite values')
        response.success = True
        response.message = ''
        response.frequencies_hz = to_field(request.frequencies_hz)
        fill_complex(response.value, values)
        response.unit = unit
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT; exit 0 on a clean shutdown, 2 on a bad parameter."""
    rclpy.init(args=args)
    node = None
    try:
        node = TyreWaveNode()
        rclpy.spin(node)
    except ParameterError as exc:
        print(f'{NODE_NAME}: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
