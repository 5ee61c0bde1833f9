"""Hub-force PSDs from a displacement PSD: ``S_FF,c(f) = |H_c(f)|^2 S_xx(f)`` per component ``c``.

For a stationary random displacement ``x`` with one-sided PSD ``S_xx`` and a
linear transfer ``F_c = H_c x`` (N/m, the model's ``HubForceTransfer``), the
force PSD is ``|H_c|^2 S_xx`` (N^2/Hz).  Unlike the complex spectra, the
components' PSDs do **not** add up to the total's: ``|sum H_c|^2 != sum |H_c|^2``
(the cross terms ``2 Re(H_a H_b*)`` are missing).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SignalError

__all__ = ['HUB_FORCE_PSD_COMPONENTS', 'hub_force_psd', 'level_db_re_1']

#: Components of the model's HubForceTransfer, in the order of HubForceSpectrum.
HUB_FORCE_PSD_COMPONENTS = ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                            'circumferential')


def hub_force_psd(transfer: object, psd_m2_per_hz: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Return ``{component: |H_component|^2 psd}`` (N^2/Hz) for every :data:`HUB_FORCE_PSD_COMPONENTS`.

    Parameters
    ----------
    transfer
        Any object with complex ``(n,)`` arrays ``total``, ``contact_patch``,
        ... in N/m (the model's ``HubForceTransfer``).
    psd_m2_per_hz
        One-sided displacement PSD, m^2/Hz, shape ``(n,)``.

    Raises
    ------
    SignalError
        A result is not finite (the PSD is so large that ``|H|^2 S`` overflows).
    """
    s = np.asarray(psd_m2_per_hz, dtype=float)
    out: dict[str, NDArray[np.float64]] = {}
    for name in HUB_FORCE_PSD_COMPONENTS:
        h = np.asarray(getattr(transfer, name))
        with np.errstate(over='ignore', invalid='ignore'):
            value = (h.real ** 2 + h.imag ** 2) * s
        if not np.isfinite(value).all():
            i = int(np.argmax(~np.isfinite(value)))
            raise SignalError(f'the {name} hub-force PSD is not finite at bin {i} (psd_m2_per_hz[{i}] = '
                              f'{float(s[i])!r} is out of range)')
        out[name] = value
    return out


def level_db_re_1(values: ArrayLike) -> NDArray[np.float64]:
    """Return ``10 log10(values / 1)`` (dB re 1 unit, e.g. 1 N^2/Hz); 0 gives -inf."""
    with np.errstate(divide='ignore'):
        level: NDArray[np.float64] = 10.0 * np.log10(np.asarray(values, dtype=float))
    return level
