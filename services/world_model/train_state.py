"""Resumable training state in a run folder's `state/`: model + optimizer as safetensors, the rest as JSON. No pickles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

STATE_DIR = "state"


def save_state(run: Path, model: torch.nn.Module, opt: torch.optim.Optimizer, progress: dict, rng: np.random.Generator) -> None:
    """progress: JSON-able counters (epoch, step, elapsed_s, ...). Written to a temp folder, then swapped in."""
    final = Path(run) / STATE_DIR
    tmp = Path(run) / (STATE_DIR + ".tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}, str(tmp / "model.safetensors"))
    sd = opt.state_dict()
    tensors = {f"{i}.{k}": v.detach().contiguous().clone() for i, st in sd["state"].items() for k, v in st.items()}
    tensors["torch_rng"] = torch.get_rng_state()
    save_file(tensors, str(tmp / "optimizer.safetensors"))
    meta = {"progress": progress, "param_groups": sd["param_groups"], "numpy_rng": rng.bit_generator.state}
    (tmp / "state.json").write_text(json.dumps(meta, indent=1))
    if final.exists():
        old = Path(run) / (STATE_DIR + ".old")
        final.rename(old)
        tmp.rename(final)
        for f in old.iterdir():
            f.unlink()
        old.rmdir()
    else:
        tmp.rename(final)


def has_state(run: Path) -> bool:
    return (Path(run) / STATE_DIR / "state.json").exists()


def load_state(run: Path, model: torch.nn.Module, opt: torch.optim.Optimizer, rng: np.random.Generator) -> dict:
    """Restores model, optimizer, torch and numpy RNG in place; returns the saved progress dict."""
    folder = Path(run) / STATE_DIR
    meta = json.loads((folder / "state.json").read_text())
    model.load_state_dict(load_file(str(folder / "model.safetensors")))
    tensors = load_file(str(folder / "optimizer.safetensors"))
    torch.set_rng_state(tensors.pop("torch_rng"))
    state: dict[int, dict] = {}
    for key, v in tensors.items():
        i, name = key.split(".", 1)
        state.setdefault(int(i), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    rng.bit_generator.state = meta["numpy_rng"]
    return meta["progress"]
