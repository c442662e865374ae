"""glibc's malloc, told to keep large blocks in the heap (settings.malloc_mmap_threshold_mb), once per process.

By default glibc serves every allocation of 128 KiB or more (a threshold it raises as such blocks are freed, up to
32 MiB) with its own `mmap`, and hands it back with `munmap` when it is freed. A stage's arrays are of that size
(a K=8, T=8 batch of 64 x 64 frames is 786 KB, its depth 1 MB, torch's activations more), so every request mapped
fresh pages and paid a page fault to zero each 4 KiB of them again. In a process that has freed enough large
blocks (the in-process path, with five backends loaded) the threshold has risen and the heap reuses them; a lone
service process never got there: the same K=8 rollout took 159-174 ms in a process of its own against 152-155 ms
beside the other backends, and 159-165 ms in its own process with the threshold set (docs/performance.md).

`keep_large_blocks(mb)` sets `M_MMAP_THRESHOLD` to `mb` MiB (allocations under it come from the heap) and
`M_TRIM_THRESHOLD` to four times that (the heap keeps up to that much freed memory at its top before returning
it), through `mallopt`. Setting either also stops glibc's own adjustment of the threshold. A process whose
environment sets MALLOC_MMAP_THRESHOLD_ or MALLOC_TRIM_THRESHOLD_ (read by glibc at start-up) keeps them; on a C
library other than glibc (musl, macOS) nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os

log = logging.getLogger("reoi.malloc")

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3   # glibc's malloc.h
TRIM_PER_MMAP = 4
ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")


def keep_large_blocks(mmap_threshold_mb: int) -> bool:
    """Keep allocations under `mmap_threshold_mb` MiB in the heap -> whether it was set (0: glibc's defaults kept)."""
    if mmap_threshold_mb <= 0 or any(name in os.environ for name in ENVIRONMENT):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):   # not glibc: no mallopt
        log.debug("no mallopt in this C library: malloc left as it is")
        return False
    size = mmap_threshold_mb << 20
    if not (mallopt(M_MMAP_THRESHOLD, size) and mallopt(M_TRIM_THRESHOLD, TRIM_PER_MMAP * size)):
        log.warning("mallopt refused a %d MiB mmap threshold: malloc left as it is", mmap_threshold_mb)
        return False
    return True
