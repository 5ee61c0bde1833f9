"""Uncertainty of fitted parameters: the covariance at a least-squares optimum, and how a params file keeps it.

A least-squares fit (:mod:`.fitting`) ends at ``x`` with the Jacobian ``J`` of
its residuals, on the fit's own scale (``ln`` of a parameter bounded away from
0, the value itself otherwise).  Linearising the residuals there (the delta
method, Gaussian errors) gives the covariance of ``x`` as
``scipy.optimize.curve_fit`` computes ``pcov`` from ``least_squares``' Jacobian:
the SVD ``J = U S V^T``, singular values below ``eps * max(J.shape) * S[0]``
dropped, ``cov = V S^-2 V^T``, scaled by the residual variance
``sum r^2 / (m - n)`` unless the residuals were divided by absolute
measurement errors (then the scale is 1).

The data do not determine a parameter when (a) it has weight in a dropped
singular direction (the residuals do not change along it: its variance is
unbounded), or (b) its relative standard deviation exceeds
:data:`MAX_RELATIVE_STD` (on the log scale ``sigma(ln p)``; on the linear
scale ``sigma / max(|p|, 1 % of its allowed range)``): its 95 % interval then
spans more than a factor e either way, or reaches past zero.  Such parameters
are flagged by name instead of being given a small error (curve_fit's
pseudo-inverse gives a direction it dropped a variance of zero).

The result travels in a second block of the fitted params file,
``tyre_wave_uncertainty: ros__parameters: {...}`` (:data:`UNCERTAINTY_BLOCK`):
a block for a node of that name, which no node has, so ``rcl``, the node and
every ``tyre-wave`` command read the tyre from its own block and leave this
one alone; :func:`read_uncertainty` reads it back.  The covariance is stored
row by row as one list (ROS parameters are flat arrays).

Prediction bands from this covariance are :mod:`.prediction_bands`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError
from .array_types import BoolArray, FloatArray
from .parameters import ParameterError, TyreParameters, read_parameter_yaml, spec_by_name

__all__ = ['DB_PER_NEPER', 'MAX_RELATIVE_STD', 'NULL_LOADING', 'UNCERTAINTY_BLOCK', 'ParameterUncertainty',
           'UncertaintyError', 'coherence_std_db', 'covariance_from_jacobian', 'critical_value',
           'read_uncertainty', 'uncertainty_yaml']

#: Node key of the uncertainty block in a fitted params file (a node of that name does not exist).
UNCERTAINTY_BLOCK = 'tyre_wave_uncertainty'
#: A parameter whose relative standard deviation exceeds this is "not determined by the data".
MAX_RELATIVE_STD = 0.5
#: A parameter with more than this share of its unit vector in the dropped singular directions is not seen.
NULL_LOADING = 1.0e-2
#: dB of level per neper: a relative change ``eps`` of a modulus is ``DB_PER_NEPER * eps`` dB.
DB_PER_NEPER = 20.0 / math.log(10.0)


class UncertaintyError(TyreWaveError, ValueError):
    """A bad uncertainty block, confidence, coherence or set of samples (the message names the field)."""


def critical_value(confidence: float, degrees_of_freedom: int | None) -> float:
    """Return the two-sided critical value of ``confidence``: Student's t with the given degrees of freedom.

    ``None`` (absolute measurement errors: the variance is known, not estimated) gives the normal
    quantile; an estimated variance has ``m - n`` degrees of freedom and so Student's t.
    """
    if not (isinstance(confidence, float | int) and 0.0 < confidence < 1.0):
        raise UncertaintyError(f'confidence must be a number between 0 and 1 (e.g. 0.95), got {confidence!r}')
    from scipy import special  # here, not at import: the node imports this module and needs it only for bands

    p = 0.5 * (1.0 + float(confidence))
    if degrees_of_freedom is None:
        return float(special.ndtri(p))                    # the normal quantile (scipy.stats.norm.ppf)
    if degrees_of_freedom < 1:
        return math.inf
    return float(special.stdtrit(degrees_of_freedom, p))  # Student's t quantile (scipy.stats.t.ppf)


def coherence_std_db(coherence: ArrayLike, averages: ArrayLike) -> FloatArray:
    """Return the standard error (dB) of a measured FRF's level from its coherence (Bendat & Piersol).

    The normalised random error of ``|H|`` estimated from ``n_d`` averages is
    ``eps = sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))`` (Bendat & Piersol, Random Data, 4th ed., Table 9.6),
    ``gamma^2`` the ordinary coherence; in dB that is ``DB_PER_NEPER * eps``.  The phase has the same
    error in radians, ``eps``.

    Raises
    ------
    UncertaintyError
        A coherence outside (0, 1) (exactly 1 means no random error: give ``std_db`` instead) or a
        number of averages that is not a whole number >= 1; the message names the first bad index.
    """
    g2 = np.asarray(coherence, dtype=float).reshape(-1)
    n_d = np.broadcast_to(np.asarray(averages, dtype=float), g2.shape)
    bad = ~(np.isfinite(g2) & (g2 > 0.0) & (g2 < 1.0))
    if bad.any():
        i = int(np.argmax(bad))
        raise UncertaintyError(f'coherence[{i}] = {float(g2[i])!r} is not allowed; the coherence gamma^2 must lie in '
                               '(0, 1) (1 has no random error: give the standard error std_db instead)')
    bad = ~(np.isfinite(n_d) & (n_d >= 1.0) & (n_d == np.round(n_d)))
    if bad.any():
        i = int(np.argmax(bad))
        raise UncertaintyError(f'averages[{i}] = {float(n_d[i])!r} is not allowed; the number of averages n_d must '
                               'be a whole number >= 1')
    eps = np.sqrt(1.0 - g2) / (np.sqrt(g2) * np.sqrt(2.0 * n_d))
    out: FloatArray = DB_PER_NEPER * eps
    return out


@dataclass(frozen=True)
class ParameterUncertainty:
    """The covariance of fitted parameters on the fit's scale, and what the data determine.

    Attributes
    ----------
    names:
        Flat parameter names, in the order of the covariance.
    log_scale:
        True where the parameter was fitted as ``ln p`` (the covariance is then of ``ln p``).
    values:
        The fitted values, each in its parameter's unit.
    covariance:
        ``(n, n)`` on the fit's scale; zero along the singular directions the data do not see.
    unseen:
        True where the parameter has weight in such a direction (its variance is unbounded).
    determined:
        False where the data do not determine the parameter (unseen, or a relative standard
        deviation above :data:`MAX_RELATIVE_STD`).
    at_bound:
        True where the fitted value sits on a bound (the interval is then one-sided in truth).
    absolute_errors:
        True when the residuals were divided by absolute measurement errors (the covariance is not
        scaled by the residual variance).
    degrees_of_freedom:
        Residuals minus parameters.
    residual_variance:
        The scale applied: ``sum r^2 / (m - n)`` of the weighted residuals, 1 with absolute errors.
    condition_number:
        Largest over smallest singular value of the Jacobian (inf when one is 0).
    lower, upper:
        Each parameter's allowed range in its unit (the fit's bounds).
    """

    names: tuple[str, ...]
    log_scale: tuple[bool, ...]
    values: tuple[float, ...]
    covariance: FloatArray
    unseen: tuple[bool, ...]
    determined: tuple[bool, ...]
    at_bound: tuple[bool, ...]
    absolute_errors: bool
    degrees_of_freedom: int
    residual_variance: float
    condition_number: float
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @property
    def fit_values(self) -> FloatArray:
        """The fitted values on the fit's scale (``ln p`` where logarithmic)."""
        v = np.array(self.values, dtype=float)
        with np.errstate(divide='ignore'):
            out: FloatArray = np.where(np.array(self.log_scale, dtype=bool), np.log(np.abs(v)), v)
        return out

    @property
    def fit_standard_deviations(self) -> FloatArray:
        """Standard deviations on the fit's scale; inf where a parameter is unseen."""
        sd = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        out: FloatArray = np.where(np.array(self.unseen, dtype=bool), np.inf, sd)
        return out

    @property
    def standard_deviations(self) -> FloatArray:
        """Standard deviations in each parameter's unit (linearised, ``p sigma(ln p)`` on the log scale)."""
        sd = self.fit_standard_deviations
        v = np.abs(np.array(self.values, dtype=float))
        out: FloatArray = np.where(np.array(self.log_scale, dtype=bool), v * sd, sd)
        return out

    @property
    def relative_standard_deviations(self) -> FloatArray:
        """``sigma(ln p)`` on the log scale, ``sigma / max(|p|, 1 % of the range)`` on the linear one."""
        return _relative_sd(self.fit_standard_deviations, np.array(self.values, dtype=float),
                            np.array(self.log_scale, dtype=bool), np.array(self.lower), np.array(self.upper))

    @property
    def correlation(self) -> FloatArray:
        """The correlation matrix (NaN where a standard deviation is 0 or the parameter unseen)."""
        sd = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        with np.errstate(divide='ignore', invalid='ignore'):
            corr: FloatArray = self.covariance / np.outer(sd, sd)
        unseen = np.array(self.unseen, dtype=bool)
        corr[unseen, :] = np.nan
        corr[:, unseen] = np.nan
        corr[~np.isfinite(corr)] = np.nan
        return corr

    @property
    def not_determined(self) -> tuple[str, ...]:
        """Names of the parameters the data do not determine."""
        return tuple(n for n, ok in zip(self.names, self.determined, strict=True) if not ok)

    def critical_value(self, confidence: float) -> float:
        """Return the two-sided critical value: normal with absolute errors, else Student's t (``m - n``)."""
        return critical_value(confidence, None if self.absolute_errors else self.degrees_of_freedom)

    def intervals(self, confidence: float) -> dict[str, tuple[float, float]]:
        """Return ``{name: (low, high)}``, the confidence interval in each unit (``exp`` of it where logarithmic).

        Unbounded (``-inf``/``inf``, 0 on the log scale) where a parameter is unseen.
        """
        c = self.critical_value(confidence)
        x, sd = self.fit_values, self.fit_standard_deviations
        with np.errstate(over='ignore', invalid='ignore'):
            lo, hi = x - c * sd, x + c * sd
            logs = np.array(self.log_scale, dtype=bool)
            lo = np.where(logs, np.exp(lo), lo)
            hi = np.where(logs, np.exp(hi), hi)
        return {n: (float(a), float(b)) for n, a, b in zip(self.names, lo, hi, strict=True)}

    def mismatches(self, tyre: TyreParameters, rel: float = 1e-9) -> list[str]:
        """Return ``name: value in the tyre vs fitted value`` for each parameter whose value differs from the fit."""
        flat = tyre.to_flat()
        out = []
        for name, value in zip(self.names, self.values, strict=True):
            have = float(flat[name])
            if not math.isclose(have, value, rel_tol=rel, abs_tol=0.0):
                out.append(f'{name} is {have:.9g} there but {value:.9g} in the fit')
        return out

    def to_block(self) -> dict[str, Any]:
        """Return the ``ros__parameters`` of :data:`UNCERTAINTY_BLOCK` (plain YAML values, flat arrays)."""
        return {
            'parameters': list(self.names),
            'fit_scales': ['log' if s else 'linear' for s in self.log_scale],
            'fitted_values': [float(v) for v in self.values],
            'standard_deviations': [float(v) for v in self.standard_deviations],
            'covariance': [float(v) for v in np.asarray(self.covariance, dtype=float).reshape(-1)],
            'determined': [bool(d) for d in self.determined],
            'unseen': [bool(u) for u in self.unseen],
            'at_bound': [bool(b) for b in self.at_bound],
            'lower_bounds': [float(v) for v in self.lower],
            'upper_bounds': [float(v) for v in self.upper],
            'absolute_errors': bool(self.absolute_errors),
            'degrees_of_freedom': int(self.degrees_of_freedom),
            'residual_variance': float(self.residual_variance),
            'condition_number': float(self.condition_number),
        }

    @classmethod
    def from_block(cls, block: Mapping[str, Any], source: str) -> ParameterUncertainty:
        """Build from the mapping :meth:`to_block` wrote; ``source`` names the file in errors.

        Raises
        ------
        UncertaintyError
            A missing or mistyped field, lists of different lengths, a covariance that is not ``n*n``
            finite values symmetric and positive semi-definite, or an unknown parameter name.
        """
        where = f'{source}: {UNCERTAINTY_BLOCK}'
        names = _strings(block, 'parameters', where)
        n = len(names)
        if n == 0 or len(set(names)) != n:
            raise UncertaintyError(f'{where}: parameters must be distinct names, at least one')
        for name in names:
            try:
                spec_by_name(name)
            except ParameterError as exc:
                raise UncertaintyError(f'{where}: {exc}') from None
        scales = _strings(block, 'fit_scales', where, n)
        if any(s not in ('log', 'linear') for s in scales):
            raise UncertaintyError(f"{where}: fit_scales must each be 'log' or 'linear', got {scales}")
        cov = np.array(_floats(block, 'covariance', where, n * n)).reshape(n, n)
        if not np.isfinite(cov).all() or not np.allclose(cov, cov.T, rtol=1e-9, atol=0.0):
            raise UncertaintyError(f'{where}: covariance must be {n}x{n} finite values (row by row), symmetric')
        scale = float(np.max(np.abs(np.diag(cov)), initial=0.0))
        if np.linalg.eigvalsh(cov).min(initial=0.0) < -1e-9 * max(scale, 1e-300):
            raise UncertaintyError(f'{where}: covariance is not positive semi-definite')
        dof = block.get('degrees_of_freedom')
        if not isinstance(dof, int) or isinstance(dof, bool):
            raise UncertaintyError(f'{where}: degrees_of_freedom must be a whole number, got {dof!r}')
        absolute = block.get('absolute_errors')
        if not isinstance(absolute, bool):
            raise UncertaintyError(f'{where}: absolute_errors must be true or false, got {absolute!r}')
        return cls(names=tuple(names), log_scale=tuple(s == 'log' for s in scales),
                   values=tuple(_floats(block, 'fitted_values', where, n)), covariance=cov,
                   unseen=tuple(_bools(block, 'unseen', where, n)),
                   determined=tuple(_bools(block, 'determined', where, n)),
                   at_bound=tuple(_bools(block, 'at_bound', where, n)), absolute_errors=absolute,
                   degrees_of_freedom=dof, residual_variance=_float(block, 'residual_variance', where),
                   condition_number=_float(block, 'condition_number', where, allow_inf=True),
                   lower=tuple(_floats(block, 'lower_bounds', where, n)),
                   upper=tuple(_floats(block, 'upper_bounds', where, n)))


def _relative_sd(sd: FloatArray, values: FloatArray, log_scale: BoolArray, lower: FloatArray,
                 upper: FloatArray) -> FloatArray:
    reference = np.maximum(np.abs(values), 0.01 * (upper - lower))
    with np.errstate(divide='ignore', invalid='ignore'):
        out: FloatArray = np.where(log_scale, sd, sd / reference)
    return out


def _field(block: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in block:
        raise UncertaintyError(f'{where}: field {key!r} is missing')
    return block[key]


def _list(block: Mapping[str, Any], key: str, where: str, n: int | None) -> list[Any]:
    value = _field(block, key, where)
    if not isinstance(value, list) or (n is not None and len(value) != n):
        size = f' of {n} values' if n is not None else ''
        raise UncertaintyError(f'{where}: field {key!r} must be a list{size}, got {str(value)[:80]}')
    return value


def _strings(block: Mapping[str, Any], key: str, where: str, n: int | None = None) -> list[str]:
    items = _list(block, key, where, n)
    if not all(isinstance(v, str) for v in items):
        raise UncertaintyError(f'{where}: field {key!r} must be a list of strings')
    return items


def _floats(block: Mapping[str, Any], key: str, where: str, n: int) -> list[float]:
    items = _list(block, key, where, n)
    if not all(isinstance(v, float) for v in items):
        raise UncertaintyError(f'{where}: field {key!r} must be a list of {n} floating-point numbers')
    return [float(v) for v in items]


def _bools(block: Mapping[str, Any], key: str, where: str, n: int) -> list[bool]:
    items = _list(block, key, where, n)
    if not all(isinstance(v, bool) for v in items):
        raise UncertaintyError(f'{where}: field {key!r} must be a list of {n} true/false values')
    return items


def _float(block: Mapping[str, Any], key: str, where: str, allow_inf: bool = False) -> float:
    value = _field(block, key, where)
    if not isinstance(value, float) or math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise UncertaintyError(f'{where}: field {key!r} must be a finite floating-point number, got {value!r}')
    return value


def covariance_from_jacobian(jacobian: ArrayLike, residuals: ArrayLike, names: Sequence[str],
                             log_scale: ArrayLike, values: ArrayLike, lower: ArrayLike, upper: ArrayLike, *,
                             absolute_errors: bool) -> ParameterUncertainty:
    """Return the delta-method covariance at a least-squares optimum (see the module docstring).

    Parameters
    ----------
    jacobian:
        ``(m, n)`` Jacobian of the (weighted) residuals with respect to the fit's variables at the optimum
        (``least_squares``' ``jac``).
    residuals:
        The ``m`` weighted residuals there.
    names, log_scale, values, lower, upper:
        Per parameter: flat name, fit scale, fitted value and bounds in its unit.
    absolute_errors:
        True when the residuals are divided by absolute standard errors: no residual-variance scaling.
    """
    jac = np.asarray(jacobian, dtype=float)
    r = np.asarray(residuals, dtype=float).reshape(-1)
    m, n = jac.shape
    logs = np.array(log_scale, dtype=bool)
    v = np.array(values, dtype=float)
    lo, hi = np.array(lower, dtype=float), np.array(upper, dtype=float)
    dof = m - n
    if not (np.isfinite(jac).all() and np.isfinite(r).all()):
        cov, unseen, condition, s2 = np.zeros((n, n)), np.ones(n, dtype=bool), math.inf, math.inf
    else:
        _, s, vt = np.linalg.svd(jac, full_matrices=False)
        threshold = np.finfo(float).eps * max(m, n) * (s[0] if s.size else 0.0)
        keep = s > threshold
        cov = (vt[keep].T / s[keep] ** 2) @ vt[keep]
        dropped = vt[~keep]
        unseen = (dropped ** 2).sum(axis=0) > NULL_LOADING if dropped.size else np.zeros(n, dtype=bool)
        if s.size < n:      # fewer residuals than parameters: the SVD has only m directions
            unseen = np.ones(n, dtype=bool)
        condition = float(s[0] / s[-1]) if s.size == n and s[-1] > 0 else math.inf
        if absolute_errors:
            s2 = 1.0
        else:
            s2 = float(r @ r) / dof if dof > 0 else math.inf
    if not math.isfinite(s2):
        cov, unseen = np.zeros((n, n)), np.ones(n, dtype=bool)
        s2 = 0.0
    cov = cov * s2
    cov = 0.5 * (cov + cov.T)
    sd = np.where(unseen, np.inf, np.sqrt(np.clip(np.diag(cov), 0.0, None)))
    rel = _relative_sd(sd, v, logs, lo, hi)
    determined = ~unseen & np.isfinite(rel) & (rel <= MAX_RELATIVE_STD)
    span = hi - lo
    at_bound = (np.abs(v - lo) <= 1e-9 * np.maximum(span, 1e-300)) | (np.abs(hi - v) <= 1e-9 * np.maximum(span, 1e-300))
    if logs.any():
        fit_lo, fit_hi, fit_v = np.log(lo[logs]), np.log(hi[logs]), np.log(v[logs])
        at_bound[logs] = (np.abs(fit_v - fit_lo) <= 1e-9) | (np.abs(fit_hi - fit_v) <= 1e-9)
    return ParameterUncertainty(
        names=tuple(names), log_scale=tuple(bool(x) for x in logs), values=tuple(float(x) for x in v),
        covariance=cov, unseen=tuple(bool(x) for x in unseen), determined=tuple(bool(x) for x in determined),
        at_bound=tuple(bool(x) for x in at_bound), absolute_errors=absolute_errors, degrees_of_freedom=int(dof),
        residual_variance=float(s2), condition_number=condition, lower=tuple(float(x) for x in lo),
        upper=tuple(float(x) for x in hi))


def uncertainty_yaml(uncertainty: ParameterUncertainty) -> str:
    """Return the text of the :data:`UNCERTAINTY_BLOCK` block, to follow a params file's tyre block.

    ``tyre-wave fit --out`` appends it to the file that :func:`.parameters.dump_tyre_yaml` writes;
    :func:`read_uncertainty` reads it back.
    """
    import yaml

    text = yaml.safe_dump({UNCERTAINTY_BLOCK: {'ros__parameters': uncertainty.to_block()}}, sort_keys=False,
                          default_flow_style=None, width=100)
    return ('# The uncertainty of the fitted parameters (docs/uncertainty.md): a block for no node, so ROS and the\n'
            '# node leave it alone; the --uncertainty option of tyre-wave stiffness, force-psd and validate reads it.\n'
            + text)


def read_uncertainty(path: str | Path) -> ParameterUncertainty:
    """Return the uncertainty block of a fitted params file (written by :func:`dump_fitted_tyre_yaml`).

    Raises
    ------
    UncertaintyError
        The file cannot be read (the reason), has no :data:`UNCERTAINTY_BLOCK` block (it was not
        written by ``tyre-wave fit``), or the block is malformed (the field).
    """
    try:
        document = read_parameter_yaml(path)
    except ParameterError as exc:
        raise UncertaintyError(str(exc)) from None
    block = document.get(UNCERTAINTY_BLOCK) if isinstance(document, Mapping) else None
    if not (isinstance(block, Mapping) and isinstance(block.get('ros__parameters'), Mapping)):
        raise UncertaintyError(f'{path}: no "{UNCERTAINTY_BLOCK}: ros__parameters:" block; write the file with '
                               '"tyre-wave fit --out FILE" (it adds the uncertainty of the fitted parameters)')
    return ParameterUncertainty.from_block(block['ros__parameters'], str(path))
