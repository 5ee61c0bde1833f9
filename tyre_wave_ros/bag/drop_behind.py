"""Bounded page cache for long bag outputs: write-behind and drop-behind on a helper thread.

A predictions bag is as large as the recording it predicts (106 kB for each
1024-bin ``HubForceSpectrum``: 38 GB for an hour of one wheel at 100 spectra/s),
and it is written once and not read again by the tool that writes it.  Left to
itself, the kernel keeps every byte of it in the page cache, so the cache grows
by the whole output.  Each new page cache page is memory the kernel must find:
on a machine whose memory is full it evicts something else (the recording
being read, the user's other files); on a virtual machine whose kernel hands
free memory back to the host (``virtio_balloon`` free page reporting), it is
memory that the host must fault in again, and the first touch of such a page
is far slower than reusing memory freed a moment before.

:class:`DropBehind` keeps the output's share of the cache near
:data:`WINDOW_BYTES`: the chunks written are gathered into steps of
:data:`STEP_BYTES`; after each step, a helper thread calls
``posix_fadvise(POSIX_FADV_DONTNEED)`` on it, which on Linux starts writing it
back to the disk (dirty pages are not dropped), and then, for everything that
lies more than :data:`WINDOW_BYTES` behind, waits until it is written back
and drops it.  The freed pages are what the next chunks are written into.
The thread can run on another core (``posix_fadvise`` and ``sync_file_range``
release the GIL), so the writing thread adds two numbers a chunk and queues
them once a step.  At most about ``WINDOW_BYTES + STEP_BYTES`` (48 MiB) of
an output stays cached.  ``bench/bench_drop_behind.py`` measures the effect
(validate with its outputs kept and deleted); see docs/bags.md.

The steps: advice after every 1 MB chunk (as first written) slowed validate
down clearly against no advice at all, steps of :data:`STEP_BYTES` only a
little.  The likely reason: each advice wakes the helper, which takes the GIL
from the writer and, in ``ext4_writepages``, the inode's block-allocation
lock that the writer's next ``writev`` needs.

Nothing here changes what is written: the advice only concerns which pages
stay cached, and the wait for the write-back (``sync_file_range(2)``, Linux)
is the helper's, not the writer's: a disk slower than the writer lets the
cache grow as it would without the advice.  It is advisory: a file system
that ignores it (tmpfs keeps its pages, they are the file), an ``OSError``
(the first one switches the advice off for that file) or a platform without
``posix_fadvise`` leave the output as it would be without it.
``TYRE_WAVE_DROP_BEHIND=0`` switches it off.
"""

from __future__ import annotations

import collections
import ctypes
import mmap
import os
import platform
import queue
import threading
from collections.abc import Callable
from pathlib import Path

__all__ = ['ENVIRONMENT_VARIABLE', 'STEP_BYTES', 'WINDOW_BYTES', 'DropBehind', 'cached_bytes', 'enabled']

#: Bytes of an output that stay in the page cache behind the writer (the most recent ones).
WINDOW_BYTES = 32 * 1024 * 1024
#: Bytes written that are gathered before the helper is given them (at most half the window).
STEP_BYTES = 16 * 1024 * 1024
#: Set to ``0`` to keep every written page in the page cache (the kernel's default behaviour).
ENVIRONMENT_VARIABLE = 'TYRE_WAVE_DROP_BEHIND'
#: The name of the helper threads (one per file being written).
THREAD_NAME = 'tyre-wave-drop-behind'


_WAIT_BEFORE, _WRITE, _WAIT_AFTER = 1, 2, 4      # SYNC_FILE_RANGE_* of <fcntl.h>


def _sync_file_range() -> Callable[[int, int, int, int], int] | None:
    """Linux's ``sync_file_range(2)`` through ctypes (the GIL released while it waits), or None."""
    if platform.system() != 'Linux':
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):    # pragma: no cover - a C library without it
        return None
    function.argtypes = (ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint)
    function.restype = ctypes.c_int
    return function


_SYNC_FILE_RANGE = _sync_file_range()


def _wait_written(fd: int, end: int) -> None:
    """Write back ``[0, end)`` of ``fd`` and wait for it (Linux; elsewhere nothing: the advice may find it dirty)."""
    if _SYNC_FILE_RANGE is not None and _SYNC_FILE_RANGE(fd, 0, end, _WAIT_BEFORE | _WRITE | _WAIT_AFTER) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))


def cached_bytes(path: str | os.PathLike[str]) -> int:
    """Return how many bytes of the file ``path`` are in the page cache (Linux ``mincore(2)``).

    ``mincore`` of a private mapping of the file: mapping it reads nothing, so the
    answer does not change what it measures.  For the benchmark and the tests.

    Raises
    ------
    OSError
        The file cannot be opened or mapped, or ``mincore`` fails (also: not Linux).
    """
    if platform.system() != 'Linux':
        raise OSError('cached_bytes needs Linux mincore(2)')
    size = Path(path).stat().st_size
    if not size:
        return 0
    with open(path, 'rb') as fh:
        mapped = mmap.mmap(fh.fileno(), size, access=mmap.ACCESS_COPY)   # writable (private): from_buffer works
    try:
        buf = ctypes.c_char.from_buffer(mapped)
        vec = (ctypes.c_ubyte * -(-size // mmap.PAGESIZE))()
        failed = ctypes.CDLL(None, use_errno=True).mincore(ctypes.c_void_p(ctypes.addressof(buf)),
                                                          ctypes.c_size_t(size), vec) != 0
        del buf                              # before close(): an exported buffer keeps the map open
        if failed:
            errno = ctypes.get_errno()
            raise OSError(errno, f'mincore: {os.strerror(errno)}')
        return sum(1 for v in bytes(vec) if v & 1) * mmap.PAGESIZE
    finally:
        mapped.close()


def enabled() -> bool:
    """Return False when ``TYRE_WAVE_DROP_BEHIND=0`` or this platform has no ``posix_fadvise``."""
    return os.environ.get(ENVIRONMENT_VARIABLE, '1').strip() != '0' and hasattr(os, 'posix_fadvise')


class DropBehind:
    """Write-behind and drop-behind of one file being written (see the module docstring).

    Call :meth:`written` after each chunk written to ``fd`` and :meth:`close`
    before ``fd`` is closed (it gives the advice still gathered or queued, so no
    advice can reach another file that reuses the descriptor number).

    Parameters
    ----------
    fd : int
        The file descriptor written to.
    window_bytes : int or None
        Bytes of the most recent chunks left in the page cache (None: :data:`WINDOW_BYTES`).
    step_bytes : int or None
        Contiguous bytes gathered before they are advised (None: :data:`STEP_BYTES`, at most
        half the window; 0 advises every chunk as it comes).
    """

    def __init__(self, fd: int, window_bytes: int | None = None, step_bytes: int | None = None) -> None:
        window_bytes = WINDOW_BYTES if window_bytes is None else int(window_bytes)
        if window_bytes < 0:
            raise ValueError(f'window_bytes must be >= 0, got {window_bytes}')
        step_bytes = min(STEP_BYTES, window_bytes // 2) if step_bytes is None else int(step_bytes)
        if step_bytes < 0:
            raise ValueError(f'step_bytes must be >= 0, got {step_bytes}')
        self.fd = fd
        self.window_bytes = window_bytes
        self.step_bytes = step_bytes
        self._step_start = 0
        self._step_length = 0                 # bytes gathered from _step_start, not yet queued
        #: The first OSError of ``posix_fadvise`` or ``sync_file_range`` (the advice stopped there), or None.
        self.error: OSError | None = None
        self._queue: queue.SimpleQueue[tuple[int, int] | None] = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=THREAD_NAME, daemon=True)
        self._thread.start()

    @classmethod
    def start(cls, fd: int, window_bytes: int | None = None, step_bytes: int | None = None) -> DropBehind | None:
        """Return a running :class:`DropBehind` for ``fd``, or None where it is switched off (:func:`enabled`)."""
        return cls(fd, window_bytes, step_bytes) if enabled() else None

    def written(self, offset: int, length: int) -> None:
        """Note that ``length`` bytes from ``offset`` were written (and handed to the kernel) just now.

        Contiguous ranges are gathered until they reach ``step_bytes``; a range
        that does not follow the gathered ones queues those first.
        """
        if length <= 0 or self._closed:
            return
        if self._step_length and self._step_start + self._step_length == offset:
            self._step_length += length
        else:
            self._queue_step()
            self._step_start, self._step_length = offset, length
        if self._step_length >= self.step_bytes:
            self._queue_step()

    def _queue_step(self) -> None:
        if self._step_length:
            self._queue.put((self._step_start, self._step_length))
            self._step_length = 0

    def close(self) -> None:
        """Give the advice gathered and queued, stop the thread and wait for it (idempotent)."""
        if not self._closed:
            self._queue_step()
            self._closed = True
            self._queue.put(None)
        self._thread.join()

    def _run(self) -> None:
        behind: collections.deque[tuple[int, int]] = collections.deque()
        held = 0
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.error is not None:
                continue                      # switched off: drain the queue until close()
            try:
                os.posix_fadvise(self.fd, item[0], item[1], os.POSIX_FADV_DONTNEED)     # start the write-back
                behind.append(item)
                held += item[1]
                end = None
                while held > self.window_bytes:
                    offset, length = behind.popleft()
                    held -= length
                    end = offset + length
                if end is not None:
                    # Everything before the window: waited for until written back (usually it is already; only
                    # this thread waits), then dropped.  From byte 0: nothing before can have been missed.
                    _wait_written(self.fd, end)
                    os.posix_fadvise(self.fd, 0, end, os.POSIX_FADV_DONTNEED)
            except OSError as exc:            # e.g. ESPIPE on a pipe; the output itself is unaffected
                self.error = exc
                behind.clear()
