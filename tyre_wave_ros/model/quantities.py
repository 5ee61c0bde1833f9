"""Named model quantities shared by the ``tyre-wave stiffness`` CLI and the ROS service.

A quantity is a complex function of frequency for a given tyre, with a unit.
Model modules register theirs with :func:`register`; front ends look them up
with :func:`evaluate` and list them with :func:`names`.  The names are part of
the public contract (the ``quantity`` field of ``GetDynamicStiffness``): never
rename one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .parameters import TyreParameters

__all__ = ['Quantity', 'QuantityError', 'evaluate', 'get', 'names', 'register', 'validate_frequencies']

#: Signature of a quantity: (tyre, frequency_hz of shape (n,)) -> complex array of shape (n,).
QuantityFunction = Callable[[TyreParameters, np.ndarray], np.ndarray]


class QuantityError(ValueError):
    """An unknown quantity name or bad frequencies."""


@dataclass(frozen=True)
class Quantity:
    """A named complex function of frequency."""

    name: str
    unit: str
    description: str
    function: QuantityFunction


_REGISTRY: dict[str, Quantity] = {}


def register(name: str, unit: str, description: str) -> Callable[[QuantityFunction], QuantityFunction]:
    """Register the decorated function as quantity ``name`` (a decorator)."""
    def decorate(function: QuantityFunction) -> QuantityFunction:
        if name in _REGISTRY:
            raise RuntimeError(f'quantity {name!r} registered twice')
        _REGISTRY[name] = Quantity(name, unit, description, function)
        return function
    return decorate


def _load_all() -> None:
    # Importing the model package imports every module that registers quantities.
    from .. import model  # noqa: F401


def names() -> list[str]:
    """Return the known quantity names, sorted."""
    _load_all()
    return sorted(_REGISTRY)


def get(name: str) -> Quantity:
    """Return quantity ``name`` or raise :class:`QuantityError` listing the known ones."""
    _load_all()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise QuantityError(f'unknown quantity {name!r}; known quantities: {", ".join(names())}') from None


def validate_frequencies(frequency_hz: object, max_count: int | None = None) -> np.ndarray:
    """Return ``frequency_hz`` as a 1-D float array, or raise :class:`QuantityError`.

    Frequencies must be finite and >= 0 (0 Hz is the static limit), at least
    one, and at most ``max_count`` if given.
    """
    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    if f.size == 0:
        raise QuantityError('frequencies_hz is empty; give at least one frequency in Hz (>= 0)')
    if max_count is not None and f.size > max_count:
        raise QuantityError(f'frequencies_hz has {f.size} values; at most {max_count} are allowed')
    bad = ~np.isfinite(f) | (f < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise QuantityError(f'frequencies_hz[{i}] = {float(f[i])!r} is not allowed; '
                            'frequencies must be finite and >= 0 Hz')
    return f


def evaluate(name: str, tyre: TyreParameters, frequency_hz: object,
             max_count: int | None = None) -> tuple[np.ndarray, str]:
    """Evaluate quantity ``name`` for ``tyre`` at ``frequency_hz``.

    Returns
    -------
    values, unit:
        Complex array of shape ``(n_freq,)`` in request order, and its unit.
    """
    quantity = get(name)
    f = validate_frequencies(frequency_hz, max_count)
    values = np.asarray(quantity.function(tyre, f), dtype=complex).reshape(f.shape)
    return values, quantity.unit
