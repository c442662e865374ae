import json

import numpy as np
import torch

from services.world_model.model.checkpoint import load_checkpoint, save_checkpoint
from services.world_model.model.runtime import WorldModelRuntime
from services.world_model.model.world_model import WorldModel
from shared.constants import IMAGE_SIZE


def _rollout(model, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(2, 2, 3, IMAGE_SIZE, IMAGE_SIZE, generator=g) * 2 - 1
    return model.rollout(obs, None, torch.rand(2, 4, 4, generator=g))


def test_round_trip_float32_is_identical(tiny_cfg, tmp_path):
    torch.manual_seed(0)
    model = WorldModel(tiny_cfg).eval()
    save_checkpoint(model, tmp_path / "ck", dtype=torch.float32)
    loaded = load_checkpoint(tmp_path / "ck")
    a, b = _rollout(model), _rollout(loaded)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert loaded.cfg == model.cfg


def test_round_trip_float16_matches_rounded_weights(tiny_cfg, tmp_path):
    torch.manual_seed(0)
    model = WorldModel(tiny_cfg).eval()
    save_checkpoint(model, tmp_path / "ck")  # fp16 weights
    with torch.no_grad():
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.half().float())
    loaded = load_checkpoint(tmp_path / "ck")
    assert torch.equal(_rollout(model)["latents"], _rollout(loaded)["latents"])
    # the checkpoint is safetensors + json only
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["config.json", "model.safetensors"]
    assert json.loads((tmp_path / "ck" / "config.json").read_text())["latent_dim"] == tiny_cfg.latent_dim


def test_runtime_rollout_numpy(tiny_cfg, tmp_path):
    torch.manual_seed(0)
    save_checkpoint(WorldModel(tiny_cfg), tmp_path / "ck")
    rt = WorldModelRuntime.from_checkpoint(tmp_path / "ck")
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 255, (2, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    plans = rng.uniform(0, 0.3, (3, 5, 4)).astype(np.float32)
    out = rt.rollout_numpy(obs, plans, proprio=np.zeros(4, np.float32))
    assert out["frames"].shape == (3, 5, IMAGE_SIZE, IMAGE_SIZE, 3) and out["frames"].dtype == np.uint8
    assert out["latents"].shape == (3, 5, tiny_cfg.num_patches, tiny_cfg.latent_dim)
    per_plan = rt.rollout_numpy(np.broadcast_to(obs, (3, *obs.shape)), plans, proprio=np.zeros((3, 4), np.float32))
    assert np.abs(per_plan["frames"].astype(int) - out["frames"]).max() <= 1
