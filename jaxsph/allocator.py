"""Keep freed XLA:CPU buffers in the process heap.

XLA:CPU allocates every intermediate of a jitted call with ``malloc``.
glibc serves a request above its mmap threshold (at most 32 MB) with a fresh
``mmap`` and returns it to the kernel on ``free``, so each step of a large
body page-faults and zeroes all of its bond arrays again (``[N, K]`` float64
is 58 MB for the 97k-particle throughput block): measured 3× the time of an
elementwise pass over a ``[27000, 80, 3]`` float64 array, and the reason
float32 was no faster than float64.  :func:`keep_heap` tells glibc to serve
large blocks from the heap and not to trim it, so the second step reuses
the first step's pages.  The cost: the process keeps its peak heap (RSS does
not shrink after a large run).

Process-wide, like ``jax_enable_x64``, so it is done where a run starts
(:func:`jaxsph.time.scan.advance`), not at import; a no-op off glibc, or with
``JAXSPH_MALLOC=system`` in the environment.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["keep_heap", "release_setup_memory"]

_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD, _M_MMAP_MAX = -1, -2, -3, -4
_done = False
_setup = False
SETUP_MMAP_THRESHOLD = 1 << 20  # bytes: set-up blocks above this are mapped, and unmapped when freed


def keep_heap() -> bool:
    """Serve large allocations from the heap and never trim it (once per
    process).  Returns whether the setting is in force."""
    global _done
    if _done:
        return _done
    mallopt = _mallopt()
    if mallopt is None:  # not glibc (macOS, musl without mallopt), or JAXSPH_MALLOC=system
        return False
    ok = mallopt(_M_MMAP_MAX, 0) == 1  # no mmap'd blocks: large ones come from the heap too
    ok &= mallopt(_M_TRIM_THRESHOLD, 1 << 40) == 1  # freed heap stays mapped for the next step
    ok &= mallopt(_M_TOP_PAD, 64 << 20) == 1  # grow the heap in 64 MB steps
    _done = bool(ok)
    return _done


def _mallopt():
    """glibc's ``mallopt``, or ``None`` (not glibc, or ``JAXSPH_MALLOC=system``)."""
    if os.environ.get("JAXSPH_MALLOC", "") == "system":
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return None


def release_setup_memory() -> bool:
    """Before a set-up (``builder.assemble``), while no run has set
    :func:`keep_heap`: serve blocks over :data:`SETUP_MMAP_THRESHOLD` by
    ``mmap``, so the set-up's large host temporaries (the bond search, the
    bond geometry's numpy copies, the contact list's candidates) go back to
    the system when freed.  glibc otherwise raises its mmap threshold to the
    largest block freed so far, and later blocks of that size come from a
    heap that does not shrink: the set-up's peak then stays in the
    process's RSS (measured on the 97,336-particle block in float64 with
    glibc's equivalent ``MALLOC_MMAP_THRESHOLD_=1048576``: set-up peak 2086
    MB without, 1771 MB with it).  Once per process; a
    no-op after :func:`keep_heap` (a run's steps then reuse the heap),
    off glibc, or with ``JAXSPH_MALLOC=system``.  Returns whether it is in
    force."""
    global _setup
    if _setup or _done:
        return _setup
    mallopt = _mallopt()
    _setup = bool(mallopt is not None and mallopt(_M_MMAP_THRESHOLD, SETUP_MMAP_THRESHOLD) == 1)
    return _setup
