"""The model calls of ``tyre_wave_node``: chunked evaluation, hub-force transfers, refusals, the grid caches.

:func:`evaluate_checked` answers the service (one quantity on a frequency
grid), :func:`transfer_checked` gives the hub-force transfer the spectra and
PSDs are multiplied by; each uses the certified surrogate where it is ready
and covers the grid, else the exact model while a surrogate build pauses
(:func:`foreground`), and returns a :class:`~tyre_wave_ros.ros.runtime.Refused`
instead of a non-finite result.  :func:`cached` keeps results and refusals
per (tyre, grid), so a failing grid is computed once.  The numbers are all
the model's.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from ..model import quantities
from ..model.evaluation import HubForceCache
from ..model.parameters import TyreParameters
from .conversions import HUB_FORCE_FIELDS, SpectrumError
from .diagnostics import WARNING_THROTTLE_S
from .runtime import TEXT_LIMIT, Refused, clip, first_non_finite
from .surrogate_service import SurrogateService

__all__ = ['EVALUATION_CHUNK', 'HUB_FORCE_PARTS', 'cached', 'evaluate_checked', 'foreground', 'transfer_checked']

#: Frequencies evaluated at a time in the service and for a hub-force transfer (bounds the working memory).
EVALUATION_CHUNK = 4096
#: Attributes of the model's hub-force transfer and spectrum, one per component.
HUB_FORCE_PARTS = tuple(attribute for _, attribute in HUB_FORCE_FIELDS)


def foreground(surrogates: SurrogateService | None) -> contextlib.AbstractContextManager[None]:
    """Mark exact work of the node: a running surrogate build pauses meanwhile (:meth:`SurrogateService.foreground`)."""
    return surrogates.foreground() if surrogates is not None else contextlib.nullcontext()


def evaluate_checked(name: str, tyre: TyreParameters, f: np.ndarray,
                     surrogates: SurrogateService | None = None) -> tuple[np.ndarray, str] | Refused:
    """Evaluate quantity ``name`` in chunks of :data:`EVALUATION_CHUNK`; a non-finite value is a refusal.

    The certified surrogate of ``surrogates`` answers instead where it is ready and covers ``f``.
    """
    hit = surrogates.try_evaluate(name, tyre, f) if surrogates is not None else None
    if hit is not None:
        return hit
    parts, unit = [], ''
    with foreground(surrogates):
        for i in range(0, f.size, EVALUATION_CHUNK):
            values, unit = quantities.evaluate(name, tyre, f[i:i + EVALUATION_CHUNK])
            parts.append(np.asarray(values, dtype=complex))
    values = np.concatenate(parts)
    bad = first_non_finite([values])
    if bad is not None:
        return Refused(f'the model gives a non-finite value (inf or NaN) at frequencies_hz[{bad}] = '
                       f'{float(f[bad])!r} Hz; no answer for this grid')
    return values, unit


def transfer_checked(cache: HubForceCache, tyre: TyreParameters, f: np.ndarray,
                     surrogates: SurrogateService | None = None) -> Any:
    """Return the hub-force transfer of ``tyre`` on ``f``, or a :class:`Refused` if any part is not finite.

    From the certified surrogate of ``surrogates`` where it is ready and covers ``f``.
    """
    transfer = surrogates.hub_transfer(tyre, f) if surrogates is not None else None
    if transfer is None:
        with foreground(surrogates):
            transfer = cache.compute(tyre, f)
    bad = first_non_finite(getattr(transfer, a) for a in HUB_FORCE_PARTS)
    if bad is not None:
        return Refused(f'the model gives a non-finite hub force (inf or NaN) at frequencies_hz[{bad}] = '
                       f'{float(f[bad])!r} Hz; no hub force for this grid')
    return transfer


def cached(lock: threading.Lock, cache: Any, key: Hashable, compute: Callable[[], Any], logger: Any,
           what: str) -> Any:
    """Return the cached value or :class:`Refused` of ``key``, else ``compute()`` it outside ``lock``.

    ``lock`` guards ``cache`` (the node's lock).  A documented refusal of the
    model is stored as a :class:`Refused`; any other exception of ``compute``
    as an internal one, logged as an error (throttled) naming ``what``.  So a
    failing grid is computed once; the caller refuses non-finite results the
    same way.
    """
    with lock:
        hit = cache.lookup(key)
    if hit is not None:
        return hit
    try:
        with np.errstate(all='ignore'):
            value = compute()
    except (quantities.QuantityError, SpectrumError, ValueError) as exc:
        value = Refused(clip(str(exc), TEXT_LIMIT))
    except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
        logger.error(clip(f'{what}: internal error: {exc!r} (further errors throttled; counts on /diagnostics)',
                          TEXT_LIMIT), throttle_duration_sec=WARNING_THROTTLE_S)
        value = Refused(clip(f'internal error: {exc}', TEXT_LIMIT), internal=True)
    with lock:
        cache.store(key, value)
    return value
