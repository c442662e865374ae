"""The thread pools of the native libraries under numpy and OpenCV, set once per process (settings.native_threads).

numpy's matmul runs on OpenBLAS (numpy's wheel bundles one, OpenCV's and scipy's wheels others) and OpenCV on its own
parallel_for pool. Each starts a worker per core, and the workers spin for a while after every call. The
stages' calls are small (64 x 64 frames, the world model's 64 x 8000 novelty distance block), so on shared
cores a second worker buys no time and its spinning takes CPU from the other processes. Measured per thread
from /proc on the K=8, T=8 demo request (docs/performance.md): OpenBLAS's worker in the world-model process
41 ms of CPU per request, OpenCV's in segmentation 17 ms and in the verifier 7 ms. OpenCV's answers are the
same bit for bit at one thread; OpenBLAS's GEMMs can differ in the last bit on some CPUs (its Haswell kernels on
an AVX-512 EPYC: 1 ulp in a few of the novelty's distances). torch's own intra-op threads are set apart (torch_threads, world_model_*_threads).

OpenBLAS reads its thread count from the environment only when it loads, so `set_native_threads` sets it at
run time on every OpenBLAS this process has loaded, through threadpoolctl (which finds the loaded libraries and
knows each build's symbol names; only OpenBLAS is limited: torch's OpenMP pool is its intra-op threads). A process
calls it once its backend has loaded, so that the libraries the backend imports are set too.
"""

from __future__ import annotations

from pathlib import Path


def set_native_threads(threads: int) -> dict[str, int]:
    """Give OpenCV and every loaded OpenBLAS `threads` threads -> {library: its thread count now}."""
    import cv2
    import numpy  # noqa: F401 - loads numpy's OpenBLAS, so that it is set too
    from threadpoolctl import ThreadpoolController

    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    cv2.setNumThreads(threads)
    openblas = ThreadpoolController().select(internal_api="openblas")
    openblas.limit(limits=threads)   # kept after the call: the limiter restores only when used as a context manager
    return {"opencv": cv2.getNumThreads(),
            **{Path(lib["filepath"]).name: lib["num_threads"] for lib in openblas.info()}}
