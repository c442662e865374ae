"""The thread pools of the native libraries under numpy and OpenCV, set once per process (settings.native_threads).

numpy's matmul runs on OpenBLAS (numpy's wheel bundles one, OpenCV's and scipy's wheels others) and OpenCV on its own
parallel_for pool. Each starts a worker per core, and the workers spin for a while after every call. The
stages' calls are small (64 x 64 frames, the world model's 64 x 8000 novelty distance block), so on shared
cores a second worker buys no time and its spinning takes CPU from the other processes. Measured per thread
from /proc on the K=8, T=8 demo request (docs/performance.md): OpenBLAS's worker in the world-model process
41 ms of CPU per request, OpenCV's in segmentation 17 ms and in the verifier 7 ms; the answers are the same
bit for bit at one thread. torch's own intra-op threads are set apart (torch_threads, world_model_*_threads).

OpenBLAS reads its thread count from the environment only when it loads, so `set_native_threads` calls
`openblas_set_num_threads` of every OpenBLAS this process has loaded (found in /proc/self/maps; not on
other systems, where only OpenCV's pool is set). A process calls it once its backend has loaded, so that the
libraries the backend imports are set too.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

# (setter, getter) per OpenBLAS build: numpy's scipy-openblas64 prefixes and suffixes its symbols, scipy's own
# scipy-openblas (32-bit integers) only prefixes them.
OPENBLAS_SYMBOLS = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


def loaded_openblas(maps: Path = Path("/proc/self/maps")) -> list[str]:
    """Paths of the OpenBLAS shared libraries mapped into this process (none where /proc is missing)."""
    try:
        lines = maps.read_text().splitlines()
    except OSError:
        return []
    paths = {line.split(maxsplit=5)[-1] for line in lines if line.count(" ") >= 5}
    return sorted(p for p in paths if "openblas" in Path(p).name.lower() and ".so" in Path(p).name)


def set_native_threads(threads: int) -> dict[str, int]:
    """Give OpenCV and every loaded OpenBLAS `threads` threads -> {library: its thread count now}."""
    import cv2
    import numpy  # noqa: F401 - loads numpy's OpenBLAS, so that it is set too

    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    cv2.setNumThreads(threads)
    counts = {"opencv": cv2.getNumThreads()}
    for path in loaded_openblas():
        library = ctypes.CDLL(path)  # already loaded: the same handle
        for setter, getter in OPENBLAS_SYMBOLS:
            if hasattr(library, setter) and hasattr(library, getter):
                getattr(library, setter)(ctypes.c_int(threads))
                counts[Path(path).name] = getattr(library, getter)()
                break
    return counts
