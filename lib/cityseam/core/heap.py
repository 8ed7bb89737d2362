"""The C heap kept by the process through a large stage (glibc's malloc only; elsewhere a no-op).

glibc serves every allocation above its mmap threshold (at most 32 MiB) with a fresh mmap and
unmaps it when freed, so each large numpy array or mesher buffer of a stage that makes thousands
of them starts on pages the kernel has to fault in and zero again. On a city-sized surface (arrays
of hundreds of MB made and dropped over and over) that zeroing is a real share of the CPU time
(bench/README.md). Inside :func:`retained_heap` malloc takes no mmaps and keeps freed memory (up to
512 MB free at the heap's top), so a freed array's pages serve the next one; on leaving, the
defaults come back and the free memory is given back to the system (``malloc_trim``). The cost
is a somewhat higher peak memory.
"""
from __future__ import annotations

import ctypes
import sys
import threading
from contextlib import contextmanager

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # mallopt parameters (malloc.h)
_DEFAULT_TRIM_THRESHOLD, _DEFAULT_MMAP_MAX = 128 * 1024, 65536
_KEPT_TRIM_THRESHOLD = 512 * 2 ** 20  # free memory beyond this at the heap's top is still returned

_lock = threading.Lock()
_depth = 0
_libc = None  # the C library with mallopt and malloc_trim; False when there is none


def _glibc():
    global _libc
    if _libc is None:
        _libc = False
        if sys.platform.startswith("linux"):
            try:
                lib = ctypes.CDLL(None)
                lib.gnu_get_libc_version.restype = ctypes.c_char_p  # glibc only: musl has none
                lib.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
                lib.mallopt.restype = ctypes.c_int
                lib.malloc_trim.argtypes = [ctypes.c_size_t]
                lib.malloc_trim.restype = ctypes.c_int
                _libc = lib
            except (OSError, AttributeError):
                pass
    return _libc or None


def available() -> bool:
    """Whether :func:`retained_heap` changes anything here (Linux with glibc)."""
    return _glibc() is not None


@contextmanager
def retained_heap():
    """malloc without mmaps inside, and keeping up to 512 MB free at the heap's top; glibc's default
    thresholds back, and the free memory returned to the system, when the outermost of nested (or
    concurrent) uses ends. (Any mallopt call turns glibc's dynamic mmap threshold off for the rest
    of the process: afterwards it stays at the 128 KiB default instead of growing with the freed
    blocks. The stage after the surface, which writes its files, was measured no slower for it:
    bench/README.md.)"""
    global _depth
    lib = _glibc()
    if lib is None:
        yield
        return
    with _lock:
        _depth += 1
        if _depth == 1:
            lib.mallopt(_M_TRIM_THRESHOLD, _KEPT_TRIM_THRESHOLD)
            lib.mallopt(_M_MMAP_MAX, 0)
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                lib.mallopt(_M_MMAP_MAX, _DEFAULT_MMAP_MAX)
                lib.mallopt(_M_TRIM_THRESHOLD, _DEFAULT_TRIM_THRESHOLD)
                lib.malloc_trim(0)
