"""Named model quantities shared by the ``tyre-wave stiffness`` CLI and the ROS service.

A quantity is a complex function of frequency for a given tyre, with a unit
(:class:`~.quantity_types.Quantity`).  The model's quantities are declared in
:mod:`.sidewall_quantities` and :mod:`.tyre_quantities` (each a ``QUANTITIES``
table) and registered here, once, when this module is imported; :func:`register`
adds others.  Front ends look them up with :func:`evaluate` and list them with
:func:`names`.  The names are part of the public contract (the ``quantity``
field of ``GetDynamicStiffness``): never rename one.

Evaluation is exact, or by the certified surrogate (:mod:`.surrogate`) where
one covers the request (:func:`evaluate_detailed`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError, short_reason
from . import sidewall_quantities, tyre_quantities
from . import surrogate as sg
from .array_types import BoolArray, ComplexArray, FloatArray
from .parameters import TyreParameters
from .quantity_types import Quantity, QuantityFunction

__all__ = ['FREQUENCY_RANGE_TEXT', 'MAX_FREQUENCY_HZ', 'METHODS', 'MIN_FREQUENCY_HZ', 'Evaluation', 'Quantity',
           'QuantityError', 'QuantityEvaluationError', 'evaluate', 'evaluate_detailed', 'frequency_allowed', 'get',
           'names', 'register', 'validate_frequencies']

#: Evaluation methods: the exact model, the certified surrogate (an error where it does not cover the
#: request), or ``auto``: the surrogate where one is built and covers the request, else exact.
METHODS = ('exact', 'surrogate', 'auto')

class QuantityError(TyreWaveError, ValueError):
    """An unknown quantity name or bad frequencies."""


class QuantityEvaluationError(QuantityError):
    """The model has no finite answer for a valid request (the message says where and why)."""


_REGISTRY: dict[str, Quantity] = {}


def register(name: str, unit: str, description: str) -> Callable[[QuantityFunction], QuantityFunction]:
    """Register the decorated function as quantity ``name`` (a decorator)."""
    def decorate(function: QuantityFunction) -> QuantityFunction:
        if name in _REGISTRY:
            raise RuntimeError(f'quantity {name!r} registered twice')
        _REGISTRY[name] = Quantity(name, unit, description, function)
        return function
    return decorate


#: The model's quantities, from the modules that declare them (registered below, once).
MODEL_QUANTITIES: tuple[Quantity, ...] = sidewall_quantities.QUANTITIES + tyre_quantities.QUANTITIES
for _quantity in MODEL_QUANTITIES:
    register(_quantity.name, _quantity.unit, _quantity.description)(_quantity.function)


def names() -> list[str]:
    """Return the known quantity names, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> Quantity:
    """Return quantity ``name`` or raise :class:`QuantityError` listing the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        shown = repr(name) if len(name) <= 80 else repr(name[:80]) + f'... ({len(name)} characters)'
        raise QuantityError(f'unknown quantity {shown}; known quantities: {", ".join(names())}') from None


#: Lowest non-zero frequency accepted by every quantity, Hz (a period of 11.6 days).
#:
#: Below it the inertia terms of the side-wall and belt equations are a negligible
#: fraction of the stiffness terms: for the paper's tyre mu_s omega^2 l_s^2 / A_s is
#: 8e-19 at 1e-6 Hz, below the double-precision resolution, so every quantity equals
#: its static value (0 Hz, which is accepted and computed exactly) to the last digit.
#: In between, the six-wave basis of the side-wall degenerates (roots 2a/2b coincide,
#: Section 2.4; the boundary matrix's reciprocal condition number falls as f) and
#: there is nothing to compute that 0 Hz does not already give: such frequencies,
#: denormals included, are refused rather than silently rounded.
MIN_FREQUENCY_HZ = 1.0e-6

#: Highest frequency accepted by every quantity, Hz.
#:
#: The side-wall and belt are thin Timoshenko shells (shear and rotary inertia,
#: Section 2.1): they mean something while the shortest wavelength is long against
#: the thickness, i.e. up to a few times the thickness-shear cut-on
#: sqrt(S/I)/(2 pi) = sqrt(12 G / rho) / (2 pi t) (about 3 kHz for the paper's
#: side-wall, 5 kHz for its belt).  The limit is independent of the tyre so that the
#: service contract does not move with a parameter: 1e6 Hz is far above the cut-on of
#: any rubber-and-cord tyre (1-10 kHz) and below the frequencies where the wave
#: solution loses its digits (1e15 Hz and above gave singular boundary matrices for
#: the paper's tyre).  Results far above the tyre's own cut-on are the equations'
#: answer, not the tyre's.
MAX_FREQUENCY_HZ = 1.0e6

#: The allowed frequencies as text, for error messages and help.
FREQUENCY_RANGE_TEXT = (f'0 Hz (the static limit) or a finite frequency from {MIN_FREQUENCY_HZ:g} to '
                        f'{MAX_FREQUENCY_HZ:g} Hz')


def frequency_allowed(frequency_hz: ArrayLike) -> BoolArray:
    """Return a boolean mask, True where ``frequency_hz`` is 0 or in [MIN_FREQUENCY_HZ, MAX_FREQUENCY_HZ].

    NaN and infinities are False.
    """
    f = np.asarray(frequency_hz, dtype=float)
    allowed: BoolArray = (f == 0.0) | ((f >= MIN_FREQUENCY_HZ) & (f <= MAX_FREQUENCY_HZ))
    return allowed


def validate_frequencies(frequency_hz: object, max_count: int | None = None,
                         field: str = 'frequencies_hz') -> FloatArray:
    """Return ``frequency_hz`` as a 1-D float array, or raise :class:`QuantityError`.

    This is the one frequency rule of the library, the CLI, the node and the bag
    tools: at least one frequency, at most ``max_count`` if given, and each 0 Hz
    (the static limit) or in [:data:`MIN_FREQUENCY_HZ`, :data:`MAX_FREQUENCY_HZ`].

    Parameters
    ----------
    frequency_hz:
        Anything numpy turns into floats, any shape (flattened), Hz.
    max_count:
        Largest number of frequencies accepted, or None.
    field:
        Name of the field in error messages (``frequencies_hz``, ``--frequencies-hz`` ...).

    Raises
    ------
    QuantityError
        Naming ``field``, the first bad index and value, and the allowed range.
    """
    try:
        f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise QuantityError(f'{field} must be numbers in Hz ({FREQUENCY_RANGE_TEXT})') from None
    if f.size == 0:
        raise QuantityError(f'{field} is empty; give at least one frequency in Hz ({FREQUENCY_RANGE_TEXT})')
    if max_count is not None and f.size > max_count:
        raise QuantityError(f'{field} has {f.size} values; at most {max_count} are allowed')
    bad = ~frequency_allowed(f)
    if bad.any():
        i = int(np.argmax(bad))
        raise QuantityError(f'{field}[{i}] = {float(f[i])!r} Hz is not allowed; frequencies must be '
                            f'{FREQUENCY_RANGE_TEXT}')
    return f


def _evaluate_exact(quantity: Quantity, tyre: TyreParameters, f: FloatArray) -> ComplexArray:
    """Evaluate the exact model with the finiteness checks of :func:`evaluate`."""
    name = quantity.name
    # Floating-point exceptions inside the model are not reported as numpy warnings: either
    # they are harmless (an evanescent wave underflowing to 0, an overflowing term that a
    # division takes back to a finite value) or they leave a non-finite value, which the check
    # below turns into an error with a reason.
    with np.errstate(over='ignore', under='ignore', invalid='ignore', divide='ignore'):
        try:
            raw = quantity.function(tyre, f)
        except (ValueError, ArithmeticError) as exc:   # includes numpy.linalg.LinAlgError
            raise QuantityEvaluationError(
                f'{name}: the model cannot be evaluated for this tyre at these frequencies: '
                f'{short_reason(exc)}') from None
        values = np.asarray(raw, dtype=complex).reshape(f.shape)
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        raise QuantityEvaluationError(
            f'{name} is not finite at frequencies_hz[{i}] = {float(f[i]):g} Hz ({complex(values[i])}); '
            'the model has no answer there for this tyre')
    return values


@dataclass(frozen=True)
class Evaluation:
    """Values of a quantity with how they were obtained.

    Attributes
    ----------
    values : ndarray (n,), complex
    unit : str
    method : str
        ``'exact'`` or ``'surrogate'`` (what was used, also for ``method='auto'``).
    error_bound : float or None
        Certified relative error bound of the surrogate values, None when exact.
    """

    values: ComplexArray
    unit: str
    method: str
    error_bound: float | None = None


def evaluate_detailed(name: str, tyre: TyreParameters, frequency_hz: object, max_count: int | None = None,
                      method: str = 'exact', surrogate: sg.TyreSurrogate | None = None) -> Evaluation:
    """Evaluate quantity ``name`` for ``tyre`` at ``frequency_hz`` by ``method`` (see :data:`METHODS`).

    ``surrogate`` is a :class:`.surrogate.TyreSurrogate` of this tyre to use; without it, ``auto`` uses
    one stored with :func:`.surrogate.store` and ``surrogate`` builds one (and stores it).  The
    surrogate answers only if it covers every frequency (all in ``[0, surrogate.max_frequency_hz]`` and
    on certified panels); otherwise ``auto`` evaluates the whole request exactly and ``surrogate``
    raises :class:`QuantityError`.  Errors as :func:`evaluate`.
    """
    if method not in METHODS:
        raise QuantityError(f'method {method!r} is not known; use one of {", ".join(METHODS)}')
    quantity = get(name)
    f = validate_frequencies(frequency_hz, max_count)
    if method != 'exact':
        model = surrogate if surrogate is not None else sg.lookup(tyre)
        if method == 'auto' and not tyre.surrogate.enabled:
            model = None
        family = sg.family_of(name)
        if method == 'surrogate':
            if family is None:
                raise QuantityError(f'quantity {name!r} has no surrogate; use method exact or auto')
            if model is None or model.tyre != tyre or family[0] not in model.families:
                try:
                    with sg.single_blas_thread(), np.errstate(all='ignore'):
                        model = sg.build_surrogate(tyre, families=(family[0],))
                except (ValueError, ArithmeticError) as exc:   # the exact model failed at a sample
                    raise QuantityEvaluationError(f'{name}: the surrogate cannot be built for this tyre: '
                                                  f'{short_reason(exc)}') from None
                sg.store(model)
        hit = model.try_evaluate(name, f) if model is not None and model.tyre == tyre else None
        if hit is not None:
            values, bound = hit
            return Evaluation(np.asarray(values, dtype=complex).reshape(f.shape), quantity.unit, 'surrogate', bound)
        if method == 'surrogate':
            assert family is not None and model is not None      # method 'surrogate' has both (above)
            idx = model.families[family[0]].panels(f)
            i = int(np.argmax(idx < 0))
            raise QuantityError(f'the surrogate of {name!r} does not cover frequencies_hz[{i}] = {float(f[i]):g} Hz '
                                f'(certified band 0-{tyre.surrogate.max_frequency_hz:g} Hz, parameter '
                                'surrogate.max_frequency_hz); use method exact or auto')
    return Evaluation(_evaluate_exact(quantity, tyre, f), quantity.unit, 'exact', None)


def evaluate(name: str, tyre: TyreParameters, frequency_hz: object,
             max_count: int | None = None, method: str = 'exact') -> tuple[ComplexArray, str]:
    """Evaluate quantity ``name`` for ``tyre`` at ``frequency_hz`` (``method``: :func:`evaluate_detailed`).

    Returns
    -------
    values, unit:
        Complex array of shape ``(n_freq,)`` in request order, every value
        finite, and its unit.

    Raises
    ------
    QuantityError
        Unknown name or frequencies outside :func:`validate_frequencies`.
    QuantityEvaluationError
        The model gives no finite answer for this tyre at these frequencies
        (a singular boundary problem, an inconsistent parameter set, an
        overflow); the message names the quantity, the frequency and the reason.
        A non-finite number is never returned.
    """
    result = evaluate_detailed(name, tyre, frequency_hz, max_count, method)
    return result.values, result.unit
