"""OpenMP worker threads that sleep while they wait, for the torch services (world model, depth).

torch's CPU kernels run on OpenMP (libgomp), whose workers by default spin between parallel regions. With
more than one intra-op thread on a machine whose cores the other stage processes share, the spinning
workers take the cores that the others need: measured here with six processes on two busy cores, an 8x8
rollout at 2 threads took 3.5 s of CPU instead of 0.42 s at 1 thread, and with passive workers 0.49 s.
`OMP_WAIT_POLICY=PASSIVE` makes them sleep instead. libgomp reads it once, when torch is first imported, so
`sleeping_openmp_workers()` runs in a service's `load_backend`, before its backend imports torch. An
explicit OMP_WAIT_POLICY in the environment wins.
"""

from __future__ import annotations

import os
import sys

POLICY = "PASSIVE"


def sleeping_openmp_workers() -> bool:
    """Set OMP_WAIT_POLICY=PASSIVE unless it is set; -> whether it can still take effect (torch not imported yet)."""
    os.environ.setdefault("OMP_WAIT_POLICY", POLICY)
    return "torch" not in sys.modules
