"""Moving arrays to the torch device of a backend (REOI_TORCH_DEVICE) and back, with one host/device sync per call.

    x = upload(images, device)                 # numpy -> tensor on `device` (pinned, asynchronous copy on CUDA)
    out = to_host({"frames": f, "depth": d})   # tensors -> numpy: every copy queued, then one synchronize
    with autocast(device, compute_dtype("bfloat16", device, "depth")):   # REOI_TORCH_DTYPE; None: float32

On the CPU both are plain conversions (no copy where numpy and torch can share memory). Imported only by the
torch backends (the embedded world model and depth network), so importing a service stays cheap.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np
import torch

log = logging.getLogger(__name__)


def upload(array: np.ndarray, device: torch.device) -> torch.Tensor:
    """array (any shape) -> tensor on `device`; to CUDA through pinned memory, non-blocking (the next kernel on the
    stream waits for it, the host does not)."""
    tensor = torch.from_numpy(np.require(array, requirements=["C", "W"]))
    if device.type == "cuda":
        return tensor.pin_memory().to(device, non_blocking=True)
    return tensor.to(device)


def to_host(tensors: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """name -> tensor (on one device) -> name -> numpy array; on CUDA each copy goes to pinned memory without
    blocking and the host waits once, for all of them. Half-precision tensors (bfloat16 / float16 under
    `autocast`, REOI_TORCH_DTYPE) come back as float32: numpy has no bfloat16."""
    tensors = {k: v.float() if v.dtype in (torch.bfloat16, torch.float16) else v for k, v in tensors.items()}
    cuda = [t.device for t in tensors.values() if t.device.type == "cuda"]
    if not cuda:
        return {k: v.cpu().numpy() for k, v in tensors.items()}
    host = {k: torch.empty(v.shape, dtype=v.dtype, pin_memory=True).copy_(v, non_blocking=True) for k, v in tensors.items()}
    torch.cuda.current_stream(cuda[0]).synchronize()
    return {k: v.numpy() for k, v in host.items()}


DTYPES = {"float32": None, "bfloat16": torch.bfloat16}   # REOI_TORCH_DTYPE -> autocast dtype (None: plain float32)


def dtype_name(dtype: torch.dtype | None) -> str:
    """compute_dtype's answer -> its REOI_TORCH_DTYPE name (None: float32), as /v1/info's `precision` says it."""
    return next(name for name, value in DTYPES.items() if value == dtype)


def has_fast_bfloat16(device: torch.device) -> bool:
    """Whether `device` computes bfloat16 natively: a CUDA card that supports it, or a CPU with AMX tiles or
    AVX512-BF16 (torch.cpu's capability checks). Elsewhere bfloat16 is emulated, and slower than float32."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        return torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()
    return False


def compute_dtype(name: str, device: torch.device, who: str) -> torch.dtype | None:
    """REOI_TORCH_DTYPE's `name` -> the dtype a backend's forward passes autocast to on `device`, or None for
    float32; bfloat16 on a device without native bfloat16 falls back to float32, with a warning (never slower)."""
    if name not in DTYPES:
        raise ValueError(f"torch dtype must be one of {', '.join(DTYPES)}, got {name!r}")
    dtype = DTYPES[name]
    if dtype is not None and not has_fast_bfloat16(device):
        log.warning("%s: %s has no native bfloat16 (AMX / AVX512-BF16 / a bf16 CUDA card): running float32", who, device)
        return None
    return dtype


def autocast(device: torch.device, dtype: torch.dtype | None):
    """The context of a backend's forward passes: torch.autocast to `dtype` on `device`, or nothing (float32)."""
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=dtype)
