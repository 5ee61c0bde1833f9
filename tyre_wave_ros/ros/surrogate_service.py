"""Background builds of the certified surrogate for the node.

:class:`SurrogateService` owns one worker thread.  :meth:`~SurrogateService.rebuild`
asks for the surrogate of a tyre and returns at once; the worker builds it
family by family (hub force first, the spectra need it) with one BLAS thread,
and drops a build as soon as a newer tyre has been asked for.  Until the
surrogate of the tyre in force is ready, :meth:`~SurrogateService.surrogate_for`
returns None and every answer is exact; a stale surrogate (of an older tyre) is
never used.  The model code (:mod:`tyre_wave_ros.model.surrogate`) knows
nothing of this thread.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..model import quantities
from ..model import surrogate as sg
from ..model.parameters import TyreParameters

__all__ = ['SurrogateService']

#: Build order: hub force and mobilities first (spectra and most requests), then the side-wall.
BUILD_ORDER = ('tyre', 'sidewall', 'sidewall_wavenumber')


#: OS priority increment (nice) of the worker thread: it gives way to the executor and the DDS threads.
WORKER_NICE = 10

#: Longest pause of the build per chunk of samples while exact answers are being computed (``foreground``):
#: the build waits for them (they would share the GIL with it), but a steady stream of exact work must not
#: keep the surrogate from ever being ready.
MAX_PAUSE_S = 0.2

#: A build starts once the node has done no exact work for this long since the tyre was asked for (a request
#: that follows a parameter change at once is answered alone, not beside the build's first chunk) ...
BUILD_QUIET_S = 0.1
#: ... or this long after it was asked for, whichever comes first.
BUILD_START_MAX_S = 0.5


def _background_priority() -> None:
    """Lower the calling thread's scheduling priority (Linux: per thread); ignore where not possible."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(),
                       os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) + WORKER_NICE)
    except (AttributeError, OSError):  # pragma: no cover - not Linux, or not allowed
        pass


class SurrogateService:
    """Build the surrogate of the tyre in force on a worker thread; answer exactly until it is ready.

    Parameters
    ----------
    logger
        An rclpy logger (or anything with ``info``/``error``), or None.
    families
        Families to build, in order (default :data:`BUILD_ORDER`).
    """

    def __init__(self, logger: Any = None, families: tuple[str, ...] = BUILD_ORDER) -> None:
        self._logger = logger
        self._families = families
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._wanted: TyreParameters | None = None
        self._generation = 0
        self._ready: sg.TyreSurrogate | None = None
        self._partial: dict[str, sg.FamilySurrogate] = {}
        self._state = 'idle'
        self._error = ''
        self._builds = 0
        self._last_build_s: float | None = None
        self._requested_at = 0.0
        self._last_ready_after_s: float | None = None
        self.answers_surrogate = 0
        self.answers_exact = 0
        self._closed = False
        self._foreground = 0
        self._foreground_ended = 0.0
        self._idle = threading.Event()
        self._idle.set()
        sg.blas_controller()      # scan the BLAS libraries here, never on the worker (deadlock, see there)
        self._thread = threading.Thread(target=self._run, name='surrogate-build', daemon=True)
        self._thread.start()

    # -- control --
    def rebuild(self, tyre: TyreParameters) -> None:
        """Ask for the surrogate of ``tyre`` (no-op if it is already built or being built); never blocks."""
        with self._wake:
            if self._wanted == tyre and self._state in ('building', 'ready', 'disabled'):
                return
            self._wanted = tyre
            self._generation += 1
            self._partial = {}
            self._state = 'building' if tyre.surrogate.enabled else 'disabled'
            self._error = ''
            self._requested_at = time.perf_counter()
            self._wake.notify()

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the worker (a running build stops at its next round of samples) and wait for it."""
        with self._wake:
            self._closed = True
            self._generation += 1
            self._wake.notify()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        _background_priority()
        while True:
            with self._wake:
                while self._state != 'building' and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                tyre, generation = self._wanted, self._generation
            if self._wait_for_quiet(generation):
                self._build(tyre, generation)

    def _wait_for_quiet(self, generation: int) -> bool:
        """Wait until no exact work for :data:`BUILD_QUIET_S` (at most :data:`BUILD_START_MAX_S`); False if superseded.

        Both run in one process: an exact answer computed beside a chunk of the build shares the GIL with it
        and takes several times as long (the first request after a parameter change, typically).
        """
        while True:
            with self._lock:
                if generation != self._generation or self._closed:
                    return False
                now = time.perf_counter()
                start_by = self._requested_at + BUILD_START_MAX_S
                quiet_since = max(self._requested_at, self._foreground_ended) if not self._foreground else None
            if now >= start_by or (quiet_since is not None and now - quiet_since >= BUILD_QUIET_S):
                return True
            time.sleep(min(0.01, max(start_by - now, 0.0)))

    def _current(self, generation: int) -> bool:
        with self._lock:
            return generation == self._generation

    def _pause_then_check(self, generation: int) -> bool:
        """Between chunks of a build: wait while exact answers are computed (at most MAX_PAUSE_S); True if cancelled."""
        self._idle.wait(MAX_PAUSE_S)
        return not self._current(generation)

    @contextlib.contextmanager
    def foreground(self) -> Iterator[None]:
        """Mark exact work the node is doing now: a running build pauses at its next chunk of samples.

        Both run in one process and share the GIL, so an exact answer computed during a build would take
        several times as long.
        """
        with self._lock:
            self._foreground += 1
            self._idle.clear()
        try:
            yield
        finally:
            with self._lock:
                self._foreground -= 1
                self._foreground_ended = time.perf_counter()
                if not self._foreground:
                    self._idle.set()

    def _build(self, tyre: TyreParameters, generation: int) -> None:
        t0 = time.perf_counter()
        built: dict[str, sg.FamilySurrogate] = {}
        try:
            with sg.single_blas_thread():
                for name in self._families:
                    if not self._current(generation):
                        return                       # a newer tyre was asked for: drop this build
                    built[name] = sg.build_family(sg.FAMILIES[name], tyre, tyre.surrogate.max_frequency_hz,
                                                  tyre.surrogate.tolerance,
                                                  cancelled=lambda: self._pause_then_check(generation))
                    with self._lock:
                        if generation == self._generation:
                            self._partial = dict(built)
        except sg.BuildCancelled:
            return                                   # superseded by a newer tyre, or closing
        except Exception as exc:  # noqa: BLE001 - the worker must survive any model failure
            with self._lock:
                if generation == self._generation:
                    self._state = 'failed'
                    self._error = f'surrogate build failed: {exc!r}'
            if self._logger is not None:
                self._logger.error(f'surrogate build failed ({exc!r}); answering exactly')
            return
        elapsed = time.perf_counter() - t0
        result = sg.TyreSurrogate(tyre, built, elapsed)
        with self._lock:
            if generation != self._generation:
                return
            self._ready = result
            self._partial = {}
            self._state = 'ready'
            self._builds += 1
            self._last_build_s = elapsed
            self._last_ready_after_s = time.perf_counter() - self._requested_at
        if self._logger is not None:
            self._logger.info(f'surrogate ready in {elapsed:.2f} s: {result.panels} panels, {result.samples} '
                              f'exact samples, certified relative error <= {result.certified_bound:.2g}')

    # -- use --
    def surrogate_for(self, tyre: TyreParameters) -> sg.TyreSurrogate | None:
        """Return the surrogate of ``tyre`` (families built so far for the tyre being built), or None."""
        with self._lock:
            if self._ready is not None and self._ready.tyre == tyre and self._wanted == tyre:
                return self._ready
            if self._partial and self._wanted == tyre:
                return sg.TyreSurrogate(tyre, dict(self._partial), 0.0)
            return None

    def try_evaluate(self, name: str, tyre: TyreParameters,
                     frequency_hz: np.ndarray) -> tuple[np.ndarray, str] | None:
        """Return ``(values, unit)`` from the surrogate of ``tyre`` if it is ready and covers the grid, else None."""
        sur = self.surrogate_for(tyre)
        hit = sur.try_evaluate(name, frequency_hz) if sur is not None else None
        if hit is None:
            with self._lock:
                self.answers_exact += 1
            return None
        values, _ = hit
        with self._lock:
            self.answers_surrogate += 1
        return np.asarray(values, dtype=complex), quantities.get(name).unit

    def hub_transfer(self, tyre: TyreParameters, frequency_hz: np.ndarray) -> Any:
        """Return the hub-force transfer (read-only arrays) from the surrogate of ``tyre``, or None."""
        sur = self.surrogate_for(tyre)
        transfer = sur.hub_force_transfer(frequency_hz) if sur is not None else None
        with self._lock:
            if transfer is None:
                self.answers_exact += 1
            else:
                self.answers_surrogate += 1
        if transfer is not None:
            for name in ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                         'circumferential', 'total'):
                getattr(transfer, name).setflags(write=False)
        return transfer

    def evaluate(self, name: str, tyre: TyreParameters, frequency_hz: np.ndarray,
                 max_count: int | None = None) -> tuple[np.ndarray, str]:
        """Evaluate like :func:`.model.quantities.evaluate` with method ``auto`` and this service's surrogate."""
        result = quantities.evaluate_detailed(name, tyre, frequency_hz, max_count, method='auto',
                                              surrogate=self.surrogate_for(tyre))
        with self._lock:
            if result.method == 'surrogate':
                self.answers_surrogate += 1
            else:
                self.answers_exact += 1
        return result.values, result.unit

    def diagnostics(self) -> dict[str, Any]:
        """Return the surrogate's state for /diagnostics (keys ``surrogate_*``)."""
        with self._lock:
            ready, state = self._ready, self._state
            out: dict[str, Any] = {
                'surrogate_state': state,
                'surrogate_builds': self._builds,
                'surrogate_families_ready': ','.join(self._partial) if state == 'building' else
                (','.join(ready.families) if ready is not None and state == 'ready' else ''),
                'surrogate_answers': self.answers_surrogate,
                'exact_answers': self.answers_exact,
            }
            if self._error:
                out['surrogate_error'] = self._error
            ready_after = self._last_ready_after_s
        if ready is not None and state == 'ready':
            out |= {
                'surrogate_build_time_s': f'{ready.build_time_s:.3f}',
                'surrogate_ready_after_request_s': f'{ready_after:.3f}',
                'surrogate_samples': ready.samples,
                'surrogate_panels': ready.panels,
                'surrogate_uncertified_panels': ready.uncertified_panels,
                'surrogate_certified_bound': f'{ready.certified_bound:.3g}',
                'surrogate_tolerance': f'{ready.tyre.surrogate.tolerance:.3g}',
                'surrogate_max_frequency_hz': f'{ready.tyre.surrogate.max_frequency_hz:g}',
            }
        return out

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait until the surrogate of the wanted tyre is ready (tests, benchmarks); True if it is."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._state in ('ready', 'failed'):
                    return self._state == 'ready'
            time.sleep(0.01)
        return False
