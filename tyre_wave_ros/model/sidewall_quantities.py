"""Side-wall quantities of the registry (:mod:`.quantities`), for the CLI and the ROS service.

Each function takes a :class:`~.parameters.TyreParameters` and frequencies in
Hz (shape ``(n,)``, 0 Hz allowed: the exact static limit) and returns a
complex array of shape ``(n,)``.  Stiffnesses are the plain Section 2 model of
``tyre.sidewall`` per unit length of belt; the transfer sign is that of Eq. (15).
:data:`QUANTITIES` lists them; :mod:`.quantities` registers them.
"""

from __future__ import annotations

from .array_types import ComplexArray, FloatArray
from .parameters import TyreParameters
from .quantity_types import Quantity, QuantityFunction
from .sidewall import sidewall_stiffness_matrices, sidewall_wavenumbers
from .strip import sidewall_circumferential_stiffness

__all__ = ['QUANTITIES']

_NOTE = 'Pinnington (2006) Section 2, plain side-wall model, per unit length of belt.'


def _vertical_input(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_stiffness_matrices(tyre.sidewall, frequency_hz).vertical_input


def _vertical_transfer(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_stiffness_matrices(tyre.sidewall, frequency_hz).vertical_transfer


def _horizontal_input(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_stiffness_matrices(tyre.sidewall, frequency_hz).horizontal_input


def _horizontal_transfer(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_stiffness_matrices(tyre.sidewall, frequency_hz).horizontal_transfer


def _root(index: int) -> QuantityFunction:
    def root(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
        return sidewall_wavenumbers(tyre.sidewall, frequency_hz)[:, index]
    return root


_ROOT_TEXT = {
    1: 'root 1 (bulging/tension wave)',
    2: 'root 2 (longitudinal wave; 0 at 0 Hz)',
    3: 'root 3 (rotational wave)',
}


def _circumferential_input(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_circumferential_stiffness(tyre.sidewall, frequency_hz)[0]


def _circumferential_transfer(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return sidewall_circumferential_stiffness(tyre.sidewall, frequency_hz)[1]


#: The side-wall quantities, in registration order.
QUANTITIES: tuple[Quantity, ...] = (
    Quantity('sidewall_vertical_input', 'N/m^2', 'Side-wall vertical input dynamic stiffness F_y1/w_y1. ' + _NOTE,
             _vertical_input),
    Quantity('sidewall_vertical_transfer', 'N/m^2',
             'Side-wall vertical transfer dynamic stiffness F_y2/w_y1 (force at the hub, Eq. 15). ' + _NOTE,
             _vertical_transfer),
    Quantity('sidewall_horizontal_input', 'N/m^2',
             'Side-wall horizontal (lateral) input dynamic stiffness F_z1/u_z1. ' + _NOTE, _horizontal_input),
    Quantity('sidewall_horizontal_transfer', 'N/m^2',
             'Side-wall horizontal (lateral) transfer dynamic stiffness F_z2/u_z1 (Eq. 15). ' + _NOTE,
             _horizontal_transfer),
    *(Quantity(f'sidewall_wavenumber_root{p}', '1/m',
               f'Side-wall wavenumber towards the hub, {text}, of Eq. (2); Im k < 0.', _root(p - 1))
      for p, text in _ROOT_TEXT.items()),
    Quantity('sidewall_circumferential_input', 'N/m^2',
             'Side-wall circumferential (in-plane shear) input stiffness of the strip fixed at the hub, '
             'Eq. (48a) with k_x = 0 (Section 3.2).', _circumferential_input),
    Quantity('sidewall_circumferential_transfer', 'N/m^2',
             'Side-wall circumferential (in-plane shear) transfer stiffness to the hub, Eq. (48b) with k_x = 0.',
             _circumferential_transfer),
)
