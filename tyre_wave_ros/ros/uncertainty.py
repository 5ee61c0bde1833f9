"""Parameter-uncertainty bands in ``tyre_wave_node``: the ``uncertainty.*`` settings and the band fields.

With ``uncertainty.file`` naming a fitted params file (``tyre-wave fit --out``,
its ``tyre_wave_uncertainty`` block, :func:`~tyre_wave_ros.model.uncertainty.read_uncertainty`),
the service answer carries ``lower_modulus``/``upper_modulus`` and each
``HubForcePsd`` ``total_level_db_lower``/``total_level_db_upper``, at the
two-sided confidence ``uncertainty.confidence``; with ``''`` (the default)
nothing is computed and the fields stay empty (``band_confidence`` 0).

The bands are the delta method of :mod:`tyre_wave_ros.model.prediction_bands`:
the library's Jacobian (:func:`~tyre_wave_ros.model.prediction_bands.linearise`)
of the level of the quantity (of the total hub-force transfer for the PSD) with
respect to the uncertain parameters, the half-width
``c sqrt(J Sigma J^T)`` (:func:`~tyre_wave_ros.model.prediction_bands.linear_limits`)
about the node's own answer.  They are taken about the tyre in force: its values
of the uncertain parameters replace the fitted ones, the covariance stays as
read.  The Jacobian needs exact model evaluations (a perturbed tyre has no
surrogate); its half-widths are kept per (quantity, tyre, grid), so a band costs
its evaluations once per grid, like the answer.

A file or confidence is checked whole before it is taken (on-set callback,
:meth:`NodeBands.check`) and swapped in after (:meth:`NodeBands.apply`): a bad
one is refused in one line naming the parameter, and the previous bands stay.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..model.cache import LruStore
from ..model.hubforce import hub_force_transfer
from ..model.parameters import ParameterError, TyreParameters, spec_by_name
from .conversions import to_field
from .diagnostics import WARNING_THROTTLE_S
from .evaluation import EVALUATION_CHUNK, cached, evaluate_checked, foreground
from .psd_conversions import fill_hub_force_psd_band
from .runtime import TEXT_LIMIT, Refused, clip, first_non_finite
from .surrogate_service import SurrogateService

if TYPE_CHECKING:        # the band code is imported when a band is first asked for, not at start-up
    from ..model.uncertainty import ParameterUncertainty

__all__ = ['CONFIDENCE', 'FILE', 'SETTINGS', 'BandState', 'NodeBands', 'about_tyre', 'check_confidence',
           'load_state', 'read_band_file']

#: The node settings of this module.
FILE = 'uncertainty.file'
CONFIDENCE = 'uncertainty.confidence'
SETTINGS = (FILE, CONFIDENCE)


@dataclass(frozen=True)
class BandState:
    """A loaded uncertainty and its confidence; ``cache`` holds level standard deviations (dB) per grid."""

    path: str
    uncertainty: ParameterUncertainty
    confidence: float
    critical: float
    cache: LruStore[Any]

    @property
    def key(self) -> tuple[str, float]:
        """The parameter values this state was made from."""
        return self.path, self.confidence


def check_confidence(value: Any) -> float:
    """Return ``value`` as a confidence in the open range (0, 1), or raise a ParameterError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, float | int) or not 0.0 < float(value) < 1.0:
        raise ParameterError(f'parameter {CONFIDENCE!r}: value {value!r} is not allowed; expected a number in the '
                             'open range (0, 1), e.g. 0.95')
    return float(value)


def read_band_file(path: str) -> ParameterUncertainty:
    """Read and check the uncertainty block of ``path``; its parameters must be numeric tyre parameters.

    The file is read as every params file is (:func:`~tyre_wave_ros.model.uncertainty.read_uncertainty`:
    a regular file, the project's safe YAML loader, size limit).

    Raises
    ------
    ParameterError
        One line naming the parameter ``uncertainty.file`` and the reason.
    """
    from ..model.uncertainty import UncertaintyError, read_uncertainty

    try:
        unc = read_uncertainty(path)
        for name in unc.names:
            spec = spec_by_name(name)
            if spec.kind is not float:
                raise UncertaintyError(f'{path}: parameter {name!r} of the uncertainty block is not a number '
                                       'parameter of the tyre')
    except (UncertaintyError, ParameterError) as exc:
        raise ParameterError(clip(f'parameter {FILE!r}: {" ".join(str(exc).split())}', TEXT_LIMIT)) from None
    return unc


def load_state(path: str, confidence: Any, cache_size: int, previous: BandState | None = None) -> BandState | None:
    """Return the state of ``(path, confidence)`` (None for ``path == ''``), reusing ``previous``'s file if the same.

    Raises
    ------
    ParameterError
        A bad confidence or file (one line naming the parameter).
    """
    c = check_confidence(confidence)
    if not path:
        return None
    if previous is not None and previous.path == path:
        unc, cache = previous.uncertainty, previous.cache
    else:
        unc, cache = read_band_file(path), LruStore(max(int(cache_size), 1))
    return BandState(path, unc, c, unc.critical_value(c), cache)


def about_tyre(unc: ParameterUncertainty, tyre: TyreParameters) -> ParameterUncertainty:
    """Return ``unc`` centred on ``tyre``: its values of the uncertain parameters, the covariance unchanged."""
    flat = tyre.to_flat()
    return dataclasses.replace(unc, values=tuple(float(flat[n]) for n in unc.names))


def level_std_db(response: Callable[[TyreParameters], np.ndarray], tyre: TyreParameters,
                 unc: ParameterUncertainty) -> np.ndarray:
    """Return ``sqrt(diag(J Sigma J^T))`` (dB) of the level of ``response`` about ``tyre`` (library Jacobian).

    Raises
    ------
    UncertaintyError
        The model has no answer at a perturbed tyre.
    """
    from ..model.prediction_bands import linear_limits, linearise

    centred = about_tyre(unc, tyre)
    lin = linearise(response, tyre, centred)
    out: np.ndarray = linear_limits(lin.level_jacobian_db, centred.covariance, 1.0)
    return out


def quantity_response(name: str, f: np.ndarray) -> Callable[[TyreParameters], np.ndarray]:
    """Return quantity ``name`` on ``f`` as a function of the tyre: the node's exact path (chunked, refusals)."""
    def response(tyre: TyreParameters) -> np.ndarray:
        answer = evaluate_checked(name, tyre, f)
        if isinstance(answer, Refused):
            raise ArithmeticError(answer.reason)
        return answer[0]
    return response


def hub_total_response(f: np.ndarray) -> Callable[[TyreParameters], np.ndarray]:
    """Return the total hub-force transfer (N/m) on ``f`` as a function of the tyre (the node's exact path)."""
    def response(tyre: TyreParameters) -> np.ndarray:
        total = hub_force_transfer(tyre, f, EVALUATION_CHUNK).total
        if first_non_finite([total]) is not None:
            raise ArithmeticError('non-finite hub force')
        return np.asarray(total)
    return response


class NodeBands:
    """The node's uncertainty bands: the state in force, its checks and the band fields of the outputs.

    ``lock`` is the node's lock (it guards the caches); ``logger`` an rclpy logger.
    """

    def __init__(self, lock: threading.Lock, logger: Any) -> None:
        self._lock = lock
        self._logger = logger
        self._state: BandState | None = None
        self._pending: BandState | None = None

    @property
    def state(self) -> BandState | None:
        """The loaded uncertainty and confidence, or None (no bands)."""
        return self._state

    # -- parameters --
    def load(self, node: Node, source: Callable[[str], str], tyre: TyreParameters) -> None:
        """Load the state of the declared parameters (start-up, configure); ``source(name)`` says where one came from.

        Raises
        ------
        ParameterError
            A bad file or confidence, naming its source and the parameter.
        """
        path, conf = (node.get_parameter(n).value for n in SETTINGS)
        try:
            state = load_state(str(path), conf, _cache_size(node))
        except ParameterError as exc:
            name = CONFIDENCE if str(exc).startswith(f'parameter {CONFIDENCE!r}') else FILE
            raise ParameterError(f'{source(name)}: {exc}') from None
        self._state = state
        if state is not None:       # off: nothing said (a refused start must stay one line)
            self._announce(state, tyre)

    def check(self, node: Node, params: Sequence[Parameter]) -> SetParametersResult:
        """Check a change of the ``uncertainty.*`` settings whole (the file read); keep it for :meth:`apply`."""
        changes = {p.name: p.value for p in params if p.name in SETTINGS}
        if not changes:
            return SetParametersResult(successful=True)
        path = str(changes.get(FILE, node.get_parameter(FILE).value))
        conf = changes.get(CONFIDENCE, node.get_parameter(CONFIDENCE).value)
        try:   # a file given again is read again (it may have been re-fitted); a new confidence alone keeps it
            self._pending = load_state(path, conf, _cache_size(node), None if FILE in changes else self._state)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def apply(self, node: Node, params: Sequence[Parameter], tyre: TyreParameters) -> list[Parameter]:
        """Swap in the state :meth:`check` prepared if ``params`` change a setting; return the other parameters."""
        if not any(p.name in SETTINGS for p in params):
            return list(params)
        key = (str(node.get_parameter(FILE).value), node.get_parameter(CONFIDENCE).value)
        pending, self._pending = self._pending, None
        if pending is None and not key[0]:
            state = None
        elif pending is not None and pending.key == key:
            state = pending
        else:   # cannot happen after check(): read again, keep the bands in force if that fails
            try:
                state = load_state(key[0], key[1], _cache_size(node), self._state)
            except ParameterError as exc:
                self._logger.error(f'{exc}; uncertainty bands unchanged')
                return [p for p in params if p.name not in SETTINGS]
        self._state = state
        self._announce(state, tyre)
        return [p for p in params if p.name not in SETTINGS]

    def _announce(self, state: BandState | None, tyre: TyreParameters) -> None:
        if state is None:
            self._logger.info('uncertainty bands off (uncertainty.file is empty)')
            return
        unc = state.uncertainty
        self._logger.info(f'uncertainty bands from {state.path} at confidence {state.confidence:g}: '
                          f'{len(unc.names)} parameters ({", ".join(unc.names)}); each new grid costs about '
                          f'{1 + 4 * len(unc.names)} model evaluations')
        wrong = unc.mismatches(tyre)
        if wrong:
            self._logger.warning(clip(f'{state.path}: {wrong[0]}; the bands are about the tyre in force', TEXT_LIMIT))

    def diagnostics(self) -> dict[str, Any]:
        """Return ``uncertainty_file`` and ``band_confidence`` for /diagnostics ('' and 0 when off)."""
        state = self._state
        return {'uncertainty_file': clip(state.path) if state else '',
                'band_confidence': f'{state.confidence:g}' if state else '0'}

    # -- outputs --
    def fill_response(self, response: Any, name: str, tyre: TyreParameters, f: np.ndarray, values: np.ndarray,
                      surrogates: SurrogateService | None) -> None:
        """Fill the band fields of a successful GetDynamicStiffness answer (nothing when off); never raises."""
        state = self._state
        if state is None:
            return
        std = self._std(state, ('quantity', name, tyre, f.tobytes()), quantity_response(name, f), tyre, surrogates,
                        f'uncertainty band of {name!r}')
        if isinstance(std, Refused):
            response.message = clip(f'no uncertainty band: {std.reason}', TEXT_LIMIT)
            return
        from ..model.uncertainty import DB_PER_NEPER

        modulus = np.abs(values)
        half = state.critical * std
        with np.errstate(over='ignore', invalid='ignore'):
            response.lower_modulus = to_field(modulus * np.exp(-half / DB_PER_NEPER))
            response.upper_modulus = to_field(modulus * np.exp(half / DB_PER_NEPER))
        response.band_confidence = state.confidence

    def fill_psd(self, msg: Any, tyre: TyreParameters, f: np.ndarray, surrogates: SurrogateService | None) -> None:
        """Fill the band fields of a HubForcePsd whose ``total_level_db`` is set (nothing when off); never raises."""
        state = self._state
        if state is None:
            return
        std = self._std(state, ('hub', tyre, f.tobytes()), hub_total_response(f), tyre, surrogates,
                        'uncertainty band of hub/force_psd')
        if isinstance(std, Refused):
            self._logger.warning(f'hub/force_psd: published without an uncertainty band: {std.reason} (further '
                                 'warnings throttled)', throttle_duration_sec=WARNING_THROTTLE_S)
            return
        level = np.asarray(msg.total_level_db, dtype=float)
        half = state.critical * std
        fill_hub_force_psd_band(msg, level - half, level + half, state.confidence)

    def _std(self, state: BandState, key: tuple[Any, ...], response: Callable[[TyreParameters], np.ndarray],
             tyre: TyreParameters, surrogates: SurrogateService | None, what: str) -> np.ndarray | Refused:
        def compute() -> np.ndarray:
            with foreground(surrogates):
                return level_std_db(response, tyre, state.uncertainty)
        value: np.ndarray | Refused = cached(self._lock, state.cache, key, compute, self._logger, what)
        return value


def _cache_size(node: Node) -> int:
    try:
        return int(node.get_parameter('cache_size').value)
    except Exception:  # noqa: BLE001 - a node without the setting (tests): a small cache
        return 16
