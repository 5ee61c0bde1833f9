"""Keep freed heap memory in the process, so that numpy's large temporaries stop costing page faults.

The model works on arrays of a few kB to a few MB per call, and allocates and
frees temporaries of that size on every call.  glibc's ``malloc`` gives such
blocks back to the kernel when they are freed (``munmap`` of blocks above
``M_MMAP_THRESHOLD``, ``sbrk`` trimming of the heap's top above
``M_TRIM_THRESHOLD``), so the next call touches fresh pages, and every first
touch of a 4 kB page is a page fault that the kernel must zero-fill.  With the
memory kept, the calls reuse pages they already touched: far fewer faults and
less time per call (``bench/bench_allocator.py`` compares the two in fresh
processes; ``docs/node.md`` has its table).

:func:`keep_freed_memory` raises both thresholds with ``mallopt(3)``, once per
process: blocks up to 32 MiB (glibc's largest ``M_MMAP_THRESHOLD``) come from
the heap, and the heap keeps up to :data:`TRIM_THRESHOLD_BYTES` of free memory
instead of returning it.  The price is memory: the process keeps the peak of
its heap (up to that much more than it uses at the moment).  The node, the
spectrum estimator and the ``tyre-wave`` CLI call it at start; a script using
the library calls it itself if it wants the same speed.  Dask workers are
left as they start (a campaign's local workers with glibc's defaults, see
:data:`GLIBC_ENVIRONMENT`): the campaign's and the fits' tasks do not call it.  It does nothing (and says why) on a C
library other than glibc, when ``TYRE_WAVE_KEEP_FREED_MEMORY=0`` is set, and
when one of glibc's own malloc variables is set.
"""

from __future__ import annotations

import ctypes
import os
import platform
import threading

#: Blocks up to this size come from the heap instead of their own ``mmap`` (glibc's maximum on 64 bit).
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
#: Free memory at the top of the heap up to this size is kept, not given back to the kernel.
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024
#: Set to ``0`` to leave ``malloc`` as the C library configured it.
ENVIRONMENT_VARIABLE = 'TYRE_WAVE_KEEP_FREED_MEMORY'

#: glibc's own malloc variables: whoever set one of them chose a policy, and it is left alone.  Dask's nanny
#: sets ``MALLOC_TRIM_THRESHOLD_=65536`` for the workers it spawns, so that freed memory goes back to the system
#: and the worker's memory reports stay true (``distributed.nanny.pre-spawn-environ``); a campaign's local
#: workers are forked from a server process started before that, and run with glibc's defaults.
GLIBC_ENVIRONMENT = ('MALLOC_TRIM_THRESHOLD_', 'MALLOC_MMAP_THRESHOLD_', 'MALLOC_TOP_PAD_', 'MALLOC_MMAP_MAX_')

_M_TRIM_THRESHOLD = -1    # glibc <malloc.h>
_M_MMAP_THRESHOLD = -3

_lock = threading.Lock()
_state: str | None = None


def keep_freed_memory() -> str:
    """Configure glibc's ``malloc`` to keep freed memory (once per process); return what was done, in words.

    The answer is ``'kept'`` when the thresholds are set (by this call or an
    earlier one), otherwise ``'unchanged: <reason>'`` (or ``'partly: ...'``
    if glibc took one threshold and refused the other).  Never raises.
    """
    global _state
    with _lock:
        if _state is None:
            _state = _configure()
        return _state


def _configure() -> str:
    if os.environ.get(ENVIRONMENT_VARIABLE, '').strip() == '0':
        return f'unchanged: {ENVIRONMENT_VARIABLE}=0'
    for name in GLIBC_ENVIRONMENT:
        if name in os.environ:
            return f'unchanged: {name} is set in the environment'
    if 'glibc.malloc.' in os.environ.get('GLIBC_TUNABLES', ''):
        return 'unchanged: GLIBC_TUNABLES sets malloc'
    if platform.system() != 'Linux' or platform.libc_ver()[0] != 'glibc':
        return 'unchanged: the C library is not glibc'
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return 'unchanged: mallopt not found'
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # M_MMAP_THRESHOLD first: setting either threshold switches glibc's own adjustment of both off.
    if mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) != 1:
        return 'unchanged: mallopt refused M_MMAP_THRESHOLD'
    if mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) != 1:     # (glibc never refuses it: any size is valid)
        return 'partly: M_MMAP_THRESHOLD set, mallopt refused M_TRIM_THRESHOLD'
    return 'kept'


def describe() -> str:
    """One line for logs and benchmark headers: the state of :func:`keep_freed_memory` in this process."""
    if _state is None:
        return 'malloc: as configured by the C library (keep_freed_memory not called)'
    if _state == 'kept':
        return (f'malloc: freed memory kept (M_MMAP_THRESHOLD {MMAP_THRESHOLD_BYTES >> 20} MiB, '
                f'M_TRIM_THRESHOLD {TRIM_THRESHOLD_BYTES >> 20} MiB)')
    return f'malloc: {_state}'
