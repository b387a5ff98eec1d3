"""A worker process that runs one run after another keeps the memory a run frees for the next.

glibc returns a large block to the kernel when it is freed (blocks above the mmap threshold
are unmapped, and the top of the heap is trimmed above the trim threshold); the next run then
faults the same pages in again: about 1,800 minor page faults and 4 ms of kernel time per
200 s sweep run of the native pair, 10 % of its CPU. :func:`keep_freed_memory` raises both
thresholds in a pool worker, so that a run's record, its scenario rows and its metrics'
arrays reuse the pages of the run before. Nothing else changes: the same allocations, the
same numbers. Elsewhere than glibc (macOS, Windows, musl without ``mallopt``) it does nothing.
"""

from __future__ import annotations

import ctypes
import sys

# mallopt(3) parameters
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3

#: blocks up to this size come from the heap [bytes] (glibc's upper limit on 64-bit systems:
#: a 200 s run's record, 20,001 x 30 doubles, is 4.8 MB)
MMAP_THRESHOLD = 32 << 20
#: free memory at the top of the heap kept for the next run [bytes]
TRIM_THRESHOLD = 64 << 20
#: grown by at least this much at a time [bytes]
TOP_PAD = 4 << 20


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds in this process; True when all three were set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = [
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD),
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
        mallopt(_M_TOP_PAD, TOP_PAD),
    ]
    return all(r == 1 for r in ok)
