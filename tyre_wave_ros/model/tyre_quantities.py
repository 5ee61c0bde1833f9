"""Full-tyre quantities of the registry (:mod:`.quantities`): hub force and belt line mobilities.

Each function takes a :class:`~.parameters.TyreParameters` and frequencies in
Hz (shape ``(n,)``, 0 Hz allowed: the static limit) and returns a complex
array of shape ``(n,)``.  :data:`QUANTITIES` lists them; :mod:`.quantities`
registers them.

* ``hub_force_*``: hub force per contact-patch displacement, N/m
  (:mod:`.hubforce`; displacement positive into the tyre, force positive
  towards the hub).  The six share one bounded cache, so asking for all of
  them on one grid computes the model once.
* ``belt_*_line_*_mobility``: ``v / f`` with f the line force per metre of
  belt width (N/m) and v the belt velocity (m/s) in the force direction
  (:mod:`.belt`), unit ``m^2/(N s)``; for a total force F spread over the belt
  width b, ``v / F = Y / b``.  0 at 0 Hz.
"""

from __future__ import annotations

from .array_types import ComplexArray, FloatArray
from .belt import belt_line_mobilities
from .evaluation import HubForceCache
from .parameters import TyreParameters
from .quantity_types import Quantity, QuantityFunction

__all__ = ['MOBILITY_UNIT', 'QUANTITIES']

_CACHE = HubForceCache(maxsize=8)
_HUB = ('Pinnington (2006) Section 4, Eqs. 49-55 and Appendix A; per metre of contact-patch displacement '
        '(into the tyre), force positive towards the hub.')
_MOB = ('Pinnington (2006) Section 5.2 (Figs. 15-17): velocity per line force per metre of belt width, '
        'unloaded tyre, belt on its side-wall foundation.')
MOBILITY_UNIT = 'm^2/(N s)'


def _hub(component: str) -> QuantityFunction:
    def quantity(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
        value: ComplexArray = getattr(_CACHE.get(tyre, frequency_hz), component)
        return value
    return quantity


def _radial_input(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return belt_line_mobilities(tyre, frequency_hz).radial_input


def _radial_transfer(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return belt_line_mobilities(tyre, frequency_hz).radial_transfer_180deg


def _tangential_input(tyre: TyreParameters, frequency_hz: FloatArray) -> ComplexArray:
    return belt_line_mobilities(tyre, frequency_hz).tangential_input


#: The full-tyre quantities, in registration order.
QUANTITIES: tuple[Quantity, ...] = (
    Quantity('hub_force_per_displacement', 'N/m',
             'Total hub force per contact-patch displacement (Eq. 49). ' + _HUB, _hub('total')),
    Quantity('hub_force_contact_patch', 'N/m',
             'Hub force through the side-walls at the contact patch, 2 K_r l_ct. ' + _HUB, _hub('contact_patch')),
    Quantity('hub_force_free_belt', 'N/m',
             'Hub force from the free belt outside the contact (Eqs. 50-55). ' + _HUB, _hub('free_belt')),
    Quantity('hub_force_free_acoustic', 'N/m',
             'Hub force of the free acoustic cavity wave (A.19). ' + _HUB, _hub('free_acoustic')),
    Quantity('hub_force_forced_acoustic', 'N/m',
             'Hub force of the acoustic wave forced by the free belt (A.23 in Eq. 50). ' + _HUB,
             _hub('forced_acoustic')),
    Quantity('hub_force_circumferential', 'N/m',
             'Circumferential side-wall term 2 K_c a int u sin(theta) of Eq. (50), which the paper drops; in the '
             'total only with coupling.include_circumferential_term. ' + _HUB, _hub('circumferential')),
    Quantity('belt_radial_line_input_mobility', MOBILITY_UNIT, 'Radial line input mobility (Fig. 15). ' + _MOB,
             _radial_input),
    Quantity('belt_radial_line_transfer_mobility_180deg', MOBILITY_UNIT,
             'Radial line transfer mobility to the diametrically opposite point (Fig. 16). ' + _MOB,
             _radial_transfer),
    Quantity('belt_tangential_line_input_mobility', MOBILITY_UNIT,
             'Tangential (circumferential) line input mobility on the belt neutral axis (Fig. 17). ' + _MOB,
             _tangential_input),
)
