"""A named model quantity: the record each quantity module declares and :mod:`.quantities` registers.

Below every module that declares quantities (:mod:`.sidewall_quantities`,
:mod:`.tyre_quantities`), so that they need not import the registry, which
imports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .array_types import ComplexArray, FloatArray
from .parameters import TyreParameters

__all__ = ['Quantity', 'QuantityFunction']

#: Signature of a quantity: (tyre, frequency_hz of shape (n,)) -> complex array of shape (n,).
QuantityFunction = Callable[[TyreParameters, FloatArray], ComplexArray]


@dataclass(frozen=True)
class Quantity:
    """A named complex function of frequency, with its unit and a one-line description."""

    name: str
    unit: str
    description: str
    function: QuantityFunction
