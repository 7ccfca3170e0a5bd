"""Keep an agent's resident memory from creeping under floods of large messages (glibc only).

A flood of megabyte payloads (refused, but copied once by the transport) interleaved with
smaller allocations fragments glibc's heaps: freed memory stays resident, and glibc's dynamic
mmap threshold moves large buffers from mmap into those heaps after the first few. Measured on a
3-agent swarm under a mission-key flood of 1 MB noise, 500 KB lists and 73 KB missions: 87-91
MB resident without this, within 80 MB with it. Elsewhere (musl, macOS) both calls do nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8
_libc: ctypes.CDLL | bool | None = None


def _load() -> ctypes.CDLL | None:
    global _libc
    if _libc is None:
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            _libc = lib if hasattr(lib, "mallopt") and hasattr(lib, "malloc_trim") else False
        except OSError:
            _libc = False
    return _libc if isinstance(_libc, ctypes.CDLL) else None


def tune(mmap_threshold: int = 128 * 1024, arenas: int = 2) -> bool:
    """Fix the mmap threshold (large buffers always mmapped, returned at once when freed) and cap
    the number of malloc arenas; whether it took effect."""
    lib = _load()
    if lib is None:
        return False
    return bool(lib.mallopt(M_MMAP_THRESHOLD, mmap_threshold)) and bool(lib.mallopt(M_ARENA_MAX, arenas))


def trim() -> None:
    """Give free heap memory back to the system (all arenas)."""
    lib = _load()
    if lib is not None:
        lib.malloc_trim(0)
