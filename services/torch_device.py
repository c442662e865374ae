"""Moving arrays to the torch device of a backend (REOI_TORCH_DEVICE) and back, with one host/device sync per call.

    x = upload(images, device)                 # numpy -> tensor on `device` (pinned, asynchronous copy on CUDA)
    out = to_host({"frames": f, "depth": d})   # tensors -> numpy: every copy queued, then one synchronize

On the CPU both are plain conversions (no copy where numpy and torch can share memory). Imported only by the
torch backends (the embedded world model and depth network), so importing a service stays cheap.
"""

from __future__ import annotations

import numpy as np
import torch


def upload(array: np.ndarray, device: torch.device) -> torch.Tensor:
    """array (any shape) -> tensor on `device`; to CUDA through pinned memory, non-blocking (the next kernel on the
    stream waits for it, the host does not)."""
    tensor = torch.from_numpy(np.require(array, requirements=["C", "W"]))
    if device.type == "cuda":
        return tensor.pin_memory().to(device, non_blocking=True)
    return tensor.to(device)


def to_host(tensors: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """name -> tensor (on one device) -> name -> numpy array; on CUDA each copy goes to pinned memory without
    blocking and the host waits once, for all of them."""
    cuda = [t.device for t in tensors.values() if t.device.type == "cuda"]
    if not cuda:
        return {k: v.cpu().numpy() for k, v in tensors.items()}
    host = {k: torch.empty(v.shape, dtype=v.dtype, pin_memory=True).copy_(v, non_blocking=True) for k, v in tensors.items()}
    torch.cuda.current_stream(cuda[0]).synchronize()
    return {k: v.numpy() for k, v in host.items()}
