"""shared.malloc: large blocks stay in glibc's heap once a process has asked (checked in a child process)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from shared.malloc import keep_large_blocks

GLIBC = platform.libc_ver()[0] == "glibc"

# A child allocates a 2 MiB block and reports how many blocks glibc holds as mmaps of their own (mallinfo2's hblks)
CHILD = """
import ctypes, sys
from shared.malloc import keep_large_blocks
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks "
                                               "keepcost").split()]
libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = Info
libc.malloc.restype, libc.free.argtypes = ctypes.c_void_p, [ctypes.c_void_p]
kept = keep_large_blocks(int(sys.argv[1]))
before = libc.mallinfo2().hblks
block = libc.malloc(2 << 20)
print(kept, libc.mallinfo2().hblks - before)
libc.free(block)
"""


def _child(mb: int, env: dict | None = None) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", CHILD, str(mb)], capture_output=True, text=True, check=True, env=env)
    kept, mapped = out.stdout.split()
    return kept, int(mapped)


@pytest.mark.skipif(not GLIBC, reason="mallopt and mallinfo2 are glibc's")
def test_a_large_block_comes_from_the_heap_once_asked():
    assert _child(0) == ("False", 1)     # glibc's default: a 2 MiB block is an mmap of its own
    assert _child(64) == ("True", 0)     # kept in the heap


@pytest.mark.skipif(not GLIBC, reason="mallopt and mallinfo2 are glibc's")
def test_the_environment_wins():
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": str(1 << 20)}   # 1 MiB, read by glibc at start-up
    assert _child(64, env) == ("False", 1)


def test_zero_leaves_malloc_alone():
    assert keep_large_blocks(0) is False
