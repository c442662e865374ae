"""The DINO-WM backend at a checkpoint's native size and action dim: stand-in 224-px checkpoints with 2-D and
10-D actions, served under a spec of that camera and action space (no 64-px round trip)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from shared.settings import Settings
from shared.spec import load_spec, spec_path
from tests.backends.conftest import FRAMESKIP, hydra_config

torch = pytest.importorskip("torch")
NATIVE = 224


def native_spec(folder: Path, action_dim: int) -> Path:
    """The kitchen spec with a 224x224 camera and `action_dim` unit axes (proprio: the same names)."""
    data = yaml.safe_load(spec_path("kitchen").read_text())
    data.update(name=f"native{action_dim}")
    data["camera"] = {"height": NATIVE, "width": NATIVE}
    names = [f"a{i}" for i in range(action_dim)]
    data["action"] = {"axes": [{"name": n, "unit": "1", "low": -1.0, "high": 1.0} for n in names], "step": "one control tick"}
    data["proprio"] = {"names": names}
    data["safety_plan"] = {"rule": "hold_and_lift", "lift_axis": "a1", "lift": 0.0, "home": [0.0] * action_dim}
    path = folder / f"native{action_dim}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def native_folder(root: Path, action_dim: int) -> Path:
    from models.standin import Decoder, Embedding, Encoder, Predictor  # the stand-in checkout's

    folder = root / f"run{action_dim}"
    (folder / "checkpoints").mkdir(parents=True)
    cfg = hydra_config(img_size=NATIVE)
    cfg["model"]["image_size"] = NATIVE
    (folder / "hydra.yaml").write_text(yaml.safe_dump(cfg))
    stats = {"action_mean": [0.0] * action_dim, "action_std": [0.5] * action_dim,
             "proprio_mean": [0.0] * action_dim, "proprio_std": [1.0] * action_dim}
    (folder / "norm_stats.json").write_text(json.dumps(stats))
    torch.save({"epoch": 1, "encoder": Encoder(emb_dim=8), "predictor": Predictor(8 + 3 + 5), "decoder": Decoder(NATIVE),
                "action_encoder": Embedding(action_dim * FRAMESKIP, 5), "proprio_encoder": Embedding(action_dim, 3)},
               folder / "checkpoints" / "model_1.pth")
    return folder


def _settings(folder: Path, src: Path, spec: Path | str) -> Settings:
    return Settings(world_model_backend="dino_wm", world_model_checkpoint=folder, world_model_trust_pickle=folder,
                    world_model_dino_wm_src=src, torch_threads=1, spec=str(spec))


@pytest.mark.parametrize("action_dim", [2, 10])
def test_native_size_and_action_dim(dino_src, tmp_path, action_dim):
    from services.world_model.backends import load_backend
    from services.world_model.serving import WorldModelServing
    from shared.contracts import RolloutRequest
    from shared.tensors import encode_array

    folder, spec_file = native_folder(tmp_path, action_dim), native_spec(tmp_path, action_dim)
    backend = load_backend(_settings(folder, dino_src, spec_file))
    obs = np.zeros((1, NATIVE, NATIVE, 3), np.uint8)
    obs[0, :, : NATIVE // 2] = 255
    plans = np.random.default_rng(0).uniform(-0.5, 0.5, (3, 4, action_dim)).astype(np.float32)
    request = RolloutRequest(observations=encode_array(obs), plans=encode_array(plans), proprio=[0.1] * action_dim)
    response = WorldModelServing(backend, load_spec(spec_file)).rollout(request)
    assert response.frames.shape == [3, 4, NATIVE, NATIVE, 3]
    call = backend.wm.calls[-1]
    visual, act = call["obs_0"]["visual"], call["act"]
    assert visual.shape == (3, 1, 3, NATIVE, NATIVE)
    assert np.allclose(visual[0, 0, :, :, : NATIVE // 2].numpy(), 1.0)     # not resized: pixel for pixel
    assert act.shape == (3, 4, action_dim * FRAMESKIP)
    assert np.allclose(act[..., :action_dim].numpy(), plans / 0.5, atol=1e-5)


def test_a_spec_whose_action_dim_the_checkpoint_does_not_take_is_refused(dino_src, tmp_path):
    from services.world_model.backends import load_backend

    folder = native_folder(tmp_path, 2)
    with pytest.raises(ValueError, match="2-d actions.*spec 'native10' has 10"):
        load_backend(_settings(folder, dino_src, native_spec(tmp_path, 10)))
    (folder / "norm_stats.json").unlink()
    cfg = yaml.safe_load((folder / "hydra.yaml").read_text())
    (folder / "hydra.yaml").write_text(yaml.safe_dump({**cfg, "normalize_action": False}))
    with pytest.raises(ValueError, match="action_encoder takes 4-d inputs; ours are 20-d"):
        load_backend(_settings(folder, dino_src, native_spec(tmp_path, 10)))
