"""OpenMP settings for the processes that run torch, made before torch is imported: workers that sleep while they
wait, and every thread's default team size.

- **Sleeping workers.** torch's CPU kernels run on OpenMP (libgomp), whose workers by default spin between
  parallel regions. With more than one intra-op thread on a machine whose cores the other stage processes share,
  the spinning workers take the cores that the others need: measured here with six processes on two busy cores,
  an 8x8 rollout at 2 threads took 3.5 s of CPU instead of 0.42 s at 1 thread, and with passive workers 0.49 s.
  `OMP_WAIT_POLICY=PASSIVE` makes them sleep instead.
- **Every thread's team size.** `torch.set_num_threads(n)`, which the backends call when they load, sets OpenMP's
  and MKL's thread counts for the calling thread only. A thread started later (a batcher's worker, a route's
  worker thread, the row and pass threads) runs MKL's matrix products on every core until an ATen parallel op
  has run in it: 300 products of 64 x 64 took 1.7 ms on the loading thread at one thread and 24.6 ms in a new
  thread with passive workers (docs/performance.md, session 15). `OMP_NUM_THREADS` is every new thread's default.

libgomp reads both once, when torch is first imported, so `openmp_before_torch()` runs in a service's
`load_backend`, before its backend imports torch. Values already in the environment win.
"""

from __future__ import annotations

import os
import sys

POLICY = "PASSIVE"


def openmp_before_torch(threads: int) -> bool:
    """Set OMP_WAIT_POLICY=PASSIVE and OMP_NUM_THREADS=threads where unset; -> whether they can still take effect
    (torch not imported yet)."""
    os.environ.setdefault("OMP_WAIT_POLICY", POLICY)
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    return "torch" not in sys.modules
