"""Hub-force samples from displacement samples in ``tyre_wave_node``: streams, a worker thread, diagnostics.

:class:`TimeDomainService` is the adapter between the node's topics and the
ROS-free streaming filter :class:`tyre_wave_ros.model.time_domain.HubForceFilter`:

* :meth:`~TimeDomainService.submit` (the executor's callback thread) checks a
  ``DisplacementSamples`` chunk (:func:`.sample_conversions.checked_samples`),
  refuses a bad one in one counted line, and queues a good one with the tyre
  in force when it arrived; it never builds or filters;
* one worker thread takes the chunks in arrival order.  The filter of a
  (tyre, sample rate) is built there the first time a chunk needs it (this
  takes seconds; :data:`MAX_FILTERS` are kept, least recently used out); the
  chunks arriving meanwhile wait in the queue, at most
  :data:`MAX_QUEUED_CHUNKS` chunks and :data:`MAX_QUEUED_SAMPLES` samples, and
  one beyond is dropped and counted (``samples_chunks_dropped_queue_full``);
  the stream then sees a gap;
* every stream (``header.frame_id``) has its own filter state, kept from one
  chunk to the next: a chunk whose stamp is more than
  :data:`GAP_TOLERANCE_SAMPLES` sample periods away from the previous stamp
  plus its length / rate (a gap, an overlap or a jump back), or whose rate
  differs from the previous one, resets the state (the tyre at rest) with a
  throttled warning and a count; a chunk of a new tyre (a parameter change)
  starts that stream's new filter from rest (counted, not a problem); no chunk
  mixes two tyres;
* a tyre that cannot be certified at a rate gives one error line when the
  build fails and a counted refusal per chunk (no output);
* at most :data:`MAX_STREAMS` streams; one without a chunk for
  :data:`STREAM_IDLE_S` seconds of wall time is forgotten.

With ``damping.law: loss_factor`` the filter runs the tyre's causal twin
(:func:`~tyre_wave_ros.model.time_domain.causal_twin`), and
:meth:`~TimeDomainService.diagnostics` states the largest in-band relative
difference between the two transfers
(:func:`~tyre_wave_ros.model.time_domain.twin_difference`).  No physics here.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.parameters import TyreParameters
from .diagnostics import WARNING_THROTTLE_S, Counters
from .runtime import TEXT_LIMIT, Refused, clip, quoted
from .sample_conversions import (
    GAP_TOLERANCE_SAMPLES,
    SampleError,
    checked_samples,
    next_stamp_ns,
    stamp_mismatch_samples,
    stamp_ns,
)

__all__ = ['GAP_TOLERANCE_SAMPLES', 'MAX_FILTERS', 'MAX_QUEUED_CHUNKS', 'MAX_QUEUED_SAMPLES', 'MAX_STREAMS',
           'SAMPLES_INPUT_TOPIC', 'SAMPLES_OUTPUT_TOPIC', 'STREAM_IDLE_S', 'TimeDomainCounters',
           'TimeDomainService']

SAMPLES_INPUT_TOPIC = 'contact_patch/displacement_samples'
SAMPLES_OUTPUT_TOPIC = 'hub/force_samples'
#: Seconds of wall time without a chunk after which a stream is forgotten (the estimator's ``stream_idle_s``).
STREAM_IDLE_S = 10.0
#: Streams (frame ids) filtered at once.
MAX_STREAMS = 64
#: Chunks waiting for the worker at most (a build at start-up: 8 wheels x 20 chunks/s for 25 s) ...
MAX_QUEUED_CHUNKS = 4096
#: ... and samples (32 MiB of float64: 8 wheels x 10 kHz for 52 s).
MAX_QUEUED_SAMPLES = 1 << 22
#: Built filters kept, one per (tyre, sample rate), least recently used first out.
MAX_FILTERS = 8


@dataclass
class TimeDomainCounters(Counters):
    """What the time domain adds to ``tyre_wave_node``'s /diagnostics (keys ``samples_*``)."""

    chunks_received: int = 0
    chunks_rejected: int = 0
    chunks_published: int = 0
    chunks_refused_uncertified: int = 0
    chunks_dropped_queue_full: int = 0
    restarts_gap: int = 0
    restarts_rate_change: int = 0
    restarts_parameters: int = 0
    streams_expired: int = 0
    filter_builds: int = 0
    streams: dict[str, str] = field(default_factory=dict)

    @property
    def problems(self) -> int:
        """Return the refused, dropped and uncertified chunks and the restarts by a gap or a rate change."""
        return (self.chunks_rejected + self.chunks_refused_uncertified + self.chunks_dropped_queue_full
                + self.restarts_gap + self.restarts_rate_change)

    def values(self) -> dict[str, Any]:
        """Return the counts as /diagnostics lists them."""
        return {
            'samples_chunks_received': self.chunks_received,
            'samples_chunks_rejected': self.chunks_rejected,
            'samples_chunks_published': self.chunks_published,
            'samples_chunks_refused_uncertified': self.chunks_refused_uncertified,
            'samples_chunks_dropped_queue_full': self.chunks_dropped_queue_full,
            'samples_restarts_gap': self.restarts_gap,
            'samples_restarts_rate_change': self.restarts_rate_change,
            'samples_restarts_parameters': self.restarts_parameters,
            'samples_streams_expired': self.streams_expired,
            'samples_filter_builds': self.filter_builds,
            'samples_streams': ', '.join(f'{k or "(no frame id)"}: {v}' for k, v in sorted(self.streams.items())),
            'samples_last_warning': self.last_problem,
        }


@dataclass
class _Chunk:
    header: Any
    frame: str
    stamp_ns: int
    rate_hz: float
    samples_m: np.ndarray
    tyre: TyreParameters


@dataclass
class _Stream:
    key: tuple[TyreParameters, float]
    filter: Any
    next_stamp_ns: int
    last_s: float


def _where(chunk: _Chunk) -> str:
    sec, nsec = divmod(chunk.stamp_ns, 1_000_000_000)
    return f'stamp {sec}.{nsec:09d} frame {quoted(chunk.frame)}'


def _default_factory() -> tuple[Callable[..., Any], Callable[..., Any], type[Exception]]:
    from ..model import time_domain as td

    return td.HubForceFilter, td.twin_difference, td.TimeDomainError


class TimeDomainService:
    """Queue ``DisplacementSamples`` chunks and filter them per stream on a worker thread (module docstring).

    Parameters
    ----------
    publish
        Called on the worker thread with ``(header, sample_rate_hz, samples)`` for each chunk filtered
        (``samples``: a :class:`~tyre_wave_ros.model.time_domain.HubForceSamples`); must not raise.
    logger
        An rclpy logger (``warning``/``error``/``info`` with ``throttle_duration_sec``), or None.
    idle_s, max_queued_chunks, max_queued_samples
        :data:`STREAM_IDLE_S`, :data:`MAX_QUEUED_CHUNKS`, :data:`MAX_QUEUED_SAMPLES` by default.
    factory
        ``(filter class, twin_difference, error class)``; default the library's
        (:mod:`tyre_wave_ros.model.time_domain`).
    """

    def __init__(self, publish: Callable[[Any, float, Any], None], logger: Any = None, *,
                 idle_s: float = STREAM_IDLE_S, max_queued_chunks: int = MAX_QUEUED_CHUNKS,
                 max_queued_samples: int = MAX_QUEUED_SAMPLES,
                 factory: tuple[Callable[..., Any], Callable[..., Any], type[Exception]] | None = None) -> None:
        self._publish = publish
        self._logger = logger
        self._idle_s = float(idle_s)
        self._max_chunks = int(max_queued_chunks)
        self._max_samples = int(max_queued_samples)
        self._factory = factory
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._queue: deque[_Chunk] = deque()
        self._queued_samples = 0
        self._busy = False
        self._closed = False
        self._tyre: TyreParameters | None = None
        self.counters = TimeDomainCounters()
        self._filters: OrderedDict[tuple[TyreParameters, float], Any] = OrderedDict()
        self._twin: dict[TyreParameters, tuple[float, float] | str] = {}
        self._streams: dict[str, _Stream] = {}
        self._building = ''
        self._thread = threading.Thread(target=self._run, name='time-domain', daemon=True)
        self._thread.start()

    # -- control (any thread) --
    def set_tyre(self, tyre: TyreParameters) -> None:
        """Use ``tyre`` for the chunks submitted from now on (those queued keep the tyre they came with)."""
        with self._lock:
            self._tyre = tyre

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the worker after the chunk it is filtering (queued chunks are dropped) and wait for it."""
        with self._wake:
            self._closed = True
            self._queue.clear()
            self._wake.notify_all()
        self._thread.join(timeout_s)

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until every chunk submitted so far has been filtered (tests, benchmarks); True if it has."""
        deadline = time.monotonic() + timeout_s
        with self._wake:
            while self._queue or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._wake.wait(min(left, 0.05))
        return True

    # -- input (the executor's thread) --
    def submit(self, msg: Any) -> None:
        """Check one ``DisplacementSamples`` chunk and queue it for the worker; count and warn if refused."""
        frame = str(msg.header.frame_id)
        stamp = stamp_ns(msg.header.stamp)
        with self._lock:
            self.counters.chunks_received += 1
            tyre = self._tyre
        try:
            rate, x = checked_samples(msg)
        except SampleError as exc:
            self._problem(f'stamp {stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d} frame {quoted(frame)}: '
                          f'chunk refused: {exc}', 'chunks_rejected')
            return
        chunk = _Chunk(msg.header, frame, stamp, rate, x, tyre)
        with self._wake:
            full = len(self._queue) >= self._max_chunks or self._queued_samples + x.size > self._max_samples
            if not full and not self._closed:
                self._queue.append(chunk)
                self._queued_samples += x.size
                self._wake.notify_all()
                return
        self._problem(f'{_where(chunk)}: chunk dropped: {self._max_chunks} chunks or {self._max_samples} samples '
                      'already wait for the time-domain worker (its filter is being built, or the input is faster '
                      'than real time); the stream restarts at the next chunk', 'chunks_dropped_queue_full')

    # -- the worker --
    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._queue and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                chunk = self._queue.popleft()
                self._queued_samples -= chunk.samples_m.size
                self._busy = True
            try:
                self._process(chunk)
            except Exception as exc:  # noqa: BLE001 - the worker must survive anything
                self._problem(f'{_where(chunk)}: chunk refused (internal error): {exc!r}', 'chunks_rejected')
            finally:
                with self._wake:
                    self._busy = False
                    self._wake.notify_all()

    def _process(self, chunk: _Chunk) -> None:
        key = (chunk.tyre, chunk.rate_hz)
        prototype = self._filter(key)
        now = time.monotonic()
        if isinstance(prototype, Refused):
            with self._lock:
                self._streams.pop(chunk.frame, None)
            self._problem(f'{_where(chunk)}: no hub-force samples: {prototype.reason}', 'chunks_refused_uncertified')
            return
        with self._lock:
            self._expire(now)
            stream = self._streams.get(chunk.frame)
            if stream is None and len(self._streams) >= MAX_STREAMS:
                full = True
            else:
                full = False
        if full:
            self._problem(f'{_where(chunk)}: chunk refused: header.frame_id would be stream {MAX_STREAMS + 1}; at '
                          f'most {MAX_STREAMS} are filtered at once, and none has been idle for {self._idle_s:g} s',
                          'chunks_rejected')
            return
        restart = ''
        if stream is not None and stream.key[1] != chunk.rate_hz:
            restart = (f'sample_rate_hz changed from {stream.key[1]:g} to {chunk.rate_hz:g} Hz: the filter starts '
                       'again from rest')
            self._count('restarts_rate_change')
            stream = None
        elif stream is not None and stream.key[0] != chunk.tyre:
            self._count('restarts_parameters')     # a parameter change: the new tyre starts from rest
            stream = None
        elif stream is not None:
            mismatch = stamp_mismatch_samples(stream.next_stamp_ns, chunk.stamp_ns, chunk.rate_hz)
            if abs(mismatch) > GAP_TOLERANCE_SAMPLES:
                restart = (f'stamp is {mismatch:+.6g} sample periods off the end of the previous chunk (more than '
                           f'{GAP_TOLERANCE_SAMPLES:g}): a gap, the filter starts again from rest')
                self._count('restarts_gap')
                stream.filter.reset()
        if stream is None:
            flt = prototype.fresh()
            flt.reset()
            stream = _Stream(key, flt, 0, now)
        if restart:
            self._problem(f'{_where(chunk)}: {restart}', None)
        out = stream.filter.process(chunk.samples_m)
        stream.next_stamp_ns = next_stamp_ns(chunk.stamp_ns, chunk.samples_m.size, chunk.rate_hz)
        stream.last_s = now
        with self._lock:
            self._streams[chunk.frame] = stream
            self.counters.streams[chunk.frame] = f'{chunk.rate_hz:g} Hz'
        self._publish(chunk.header, chunk.rate_hz, out)
        self._count('chunks_published')

    def _filter(self, key: tuple[TyreParameters, float]) -> Any:
        """Return the built filter of ``key`` (building it now if needed), or a :class:`Refused`."""
        with self._lock:
            found = self._filters.get(key)
            if found is not None:
                self._filters.move_to_end(key)
                return found
            self._building = f'{key[1]:g} Hz'
        tyre, rate = key
        filter_class, twin_difference, error = self._factory or _default_factory()
        started = time.perf_counter()
        twin: tuple[float, float] | str | None = None
        try:
            built: Any = filter_class(tyre, rate)
        except error as exc:
            built = Refused(clip(f'no certified time-domain filter for tyre {tyre.name!r} at {rate:g} Hz: {exc}',
                                 TEXT_LIMIT))
        except Exception as exc:  # noqa: BLE001 - the worker must survive any model failure
            built = Refused(clip(f'building the time-domain filter at {rate:g} Hz failed: {exc!r}', TEXT_LIMIT), True)
        elapsed = time.perf_counter() - started
        if not isinstance(built, Refused) and tyre not in self._twin:
            try:
                diff, at_hz = twin_difference(tyre, float(built.band_hz[1]))
                twin = (float(diff), float(at_hz))
            except Exception as exc:  # noqa: BLE001 - a diagnostic only: the filter is served anyway
                twin = clip(f'not computed ({exc})')
        with self._lock:
            self._building = ''
            self._filters[key] = built
            while len(self._filters) > MAX_FILTERS:
                self._filters.popitem(last=False)
            if twin is not None:
                self._twin[tyre] = twin
            kept = {t for t, _ in self._filters}
            self._twin = {t: v for t, v in self._twin.items() if t in kept}
            if not isinstance(built, Refused):
                self.counters.filter_builds += 1
        if self._logger is None:
            return built
        if isinstance(built, Refused):
            self._logger.error(f'{built.reason}; chunks at this rate give no hub-force samples (each refusal '
                               'counted on /diagnostics)')
        else:
            lo, hi = built.band_hz
            text = (f'time-domain filter for {rate:g} Hz ready in {elapsed:.2f} s: band {lo:g}..{hi:g} Hz, largest '
                    f'relative error {built.max_relative_error:.3g}')
            self._logger.info(f'{text}; runs {self._runs_text(tyre)}')
        return built

    def _runs_text(self, tyre: TyreParameters) -> str:
        """Say what the filter runs: the tyre itself, or its causal twin and their largest in-band difference."""
        twin = self._twin.get(tyre)
        if twin is None:
            return 'the causal twin of the tyre (no filter built yet)'
        if isinstance(twin, str):
            return f'the causal twin of the tyre (in-band difference {twin})'
        diff, at_hz = twin
        if diff == 0.0 and at_hz == 0.0:
            return 'the tyre itself (it is causal)'
        return (f'the causal twin of the tyre: largest in-band relative difference of the total from the tyre '
                f'{diff:.3g} at {at_hz:g} Hz')

    def _expire(self, now_s: float) -> list[str]:
        """Forget the streams without a chunk for ``idle_s`` (caller holds the lock); return their frame ids."""
        expired = [frame for frame, s in self._streams.items() if now_s - s.last_s > self._idle_s]
        for frame in expired:
            del self._streams[frame]
            self.counters.streams.pop(frame, None)
        self.counters.streams_expired += len(expired)
        return expired

    def _count(self, name: str) -> None:
        with self._lock:
            setattr(self.counters, name, getattr(self.counters, name) + 1)

    def _problem(self, text: str, counter: str | None) -> None:
        """Count ``counter`` (if any), keep ``text`` as the last warning and log it (throttled)."""
        text = clip(text, TEXT_LIMIT)
        with self._lock:
            if counter is not None:
                setattr(self.counters, counter, getattr(self.counters, counter) + 1)
            self.counters.last_problem = text
        if self._logger is not None:
            with contextlib.suppress(Exception):
                self._logger.warning(f'{SAMPLES_INPUT_TOPIC}: {text} (further warnings throttled; counts on '
                                     '/diagnostics)', throttle_duration_sec=WARNING_THROTTLE_S)

    # -- diagnostics --
    def new_problems(self) -> tuple[int, str]:
        """Return the problems counted since the previous call (marking them reported) and the last one."""
        with self._lock:
            return self.counters.new_problems(), self.counters.last_problem

    def diagnostics(self) -> dict[str, Any]:
        """Return the counts and the filters' state for /diagnostics (keys ``samples_*``, ``time_domain_*``)."""
        with self._lock:
            self._expire(time.monotonic())
            values = self.counters.values()
            filters = list(self._filters.items())
            tyre = self._tyre
            values['samples_queued_chunks'] = len(self._queue)
            values['time_domain_state'] = (f'building the filter for {self._building}' if self._building else
                                           ('ready' if filters else 'idle (no chunk yet)'))
        described = []
        for (t, rate), built in filters:
            if t != tyre:
                continue
            if isinstance(built, Refused):
                described.append(f'{rate:g} Hz: refused')
            else:
                lo, hi = built.band_hz
                described.append(f'{rate:g} Hz: band {lo:g}..{hi:g} Hz, largest relative error '
                                 f'{built.max_relative_error:.3g}')
        values['time_domain_filters'] = '; '.join(described)
        if tyre is not None:
            values['time_domain_runs'] = self._runs_text(tyre)
        return values
