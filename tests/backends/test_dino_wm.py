"""The DINO-WM backend on a stand-in checkpoint folder: trust gate, hydra.yaml, stats, conventions."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from shared.constants import IMAGE_SIZE
from shared.settings import Settings
from services.world_model.backends import load_backend
from services.world_model.backends.dino_wm import DinoWMWorldModel, dino_actions, history_actions
from services.world_model.backends.dino_wm_folder import (
    TRUST_SETTING, DinoWMConfig, UntrustedCheckpoint, find_checkpoint, load_norm_stats, load_pickled,
)
from services.world_model.model.config import NormStats
from tests.backends.conftest import FRAMESKIP, IMG, NUM_HIST, STATS, hydra_config

torch = pytest.importorskip("torch")


def settings_for(folder: Path, src: Path, trust: Path | None) -> Settings:
    return Settings(world_model_backend="dino_wm", world_model_checkpoint=folder, world_model_trust_pickle=trust,
                    world_model_dino_wm_src=src, torch_threads=1)


def forbid_torch_load(monkeypatch):
    def _refuse(*args, **kwargs):
        raise AssertionError("torch.load ran before the trust check")

    monkeypatch.setattr(torch, "load", _refuse)


# ---- the trust gate ----------------------------------------------------------------------------
def test_refuses_without_the_trust_setting_and_names_it(dino_folder, dino_src, monkeypatch):
    forbid_torch_load(monkeypatch)
    with pytest.raises(UntrustedCheckpoint, match=TRUST_SETTING) as err:
        load_backend(settings_for(dino_folder, dino_src, None))
    assert str(dino_folder.resolve()) in str(err.value)


def test_refuses_when_the_setting_names_another_folder(dino_folder, dino_src, tmp_path, monkeypatch):
    forbid_torch_load(monkeypatch)
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(UntrustedCheckpoint, match="another folder"):
        load_backend(settings_for(dino_folder, dino_src, other))
    with pytest.raises(UntrustedCheckpoint, match="another folder"):   # a parent folder is not the folder
        load_backend(settings_for(dino_folder, dino_src, dino_folder.parent))


def test_refuses_a_pickle_outside_the_trusted_folder(dino_folder, tmp_path, monkeypatch):
    forbid_torch_load(monkeypatch)
    outside = tmp_path / "decoder.pth"
    outside.write_bytes(b"")
    with pytest.raises(UntrustedCheckpoint, match="outside"):
        load_pickled(outside, dino_folder, dino_folder)


def test_trusted_folder_loads_through_a_symlink(dino_folder, dino_src, tmp_path):
    link = tmp_path / "models_link"
    link.symlink_to(dino_folder)
    backend = load_backend(settings_for(link, dino_src, dino_folder))
    assert backend.name == "dino_wm" and backend.model == "dino_wm:run@2"


def test_readyz_reports_the_refusal(dino_folder, dino_src):
    from fastapi.testclient import TestClient

    from services.world_model.app import create_app

    import threading

    with TestClient(create_app(settings_for(dino_folder, dino_src, None))) as client:
        for thread in threading.enumerate():  # the backend loads in the lifespan's background thread
            if thread.name == "world_model-load":
                thread.join(timeout=60)
        body = client.get("/readyz").json()
    assert not body["ready"] and TRUST_SETTING in body["error"]


def test_the_only_unsafe_torch_load_is_the_guarded_one():
    """Every `torch.load(` in the code without weights_only=True is load_pickled's (trust-checked)."""
    root = Path(__file__).resolve().parents[2]
    unsafe = []
    for folder in ("shared", "services", "gateway", "reoi", "sim"):
        for path in (root / folder).rglob("*.py"):
            function = None
            for line in path.read_text().splitlines():
                if line.lstrip().startswith("def "):
                    function = line.split("def ", 1)[1].split("(")[0]
                if "torch.load(" in line and "weights_only=True" not in line:
                    unsafe.append((path.relative_to(root).as_posix(), function))
    assert unsafe == [("services/world_model/backends/dino_wm_folder.py", "load_pickled")]


# ---- folder, config, stats ---------------------------------------------------------------------
def test_hydra_yaml_parsing(dino_folder):
    cfg = DinoWMConfig.from_yaml(dino_folder / "hydra.yaml")
    assert (cfg.img_size, cfg.frameskip, cfg.num_hist, cfg.env_name) == (IMG, FRAMESKIP, NUM_HIST, "kitchen")
    target, kwargs = cfg.model_kwargs()
    assert target == "models.visual_world_model.VWorldModel"
    assert kwargs["action_dim"] == 5 and kwargs["proprio_dim"] == 3 and kwargs["train_predictor"] is True
    assert DinoWMConfig(img_size=224).encoder_image_size == 196      # 224 // 16 * 14, DINOv2's patch grid


@pytest.mark.parametrize("bad", [{"num_pred": 2}, {"has_decoder": False}, {"img_size": 100}, {"concat_dim": 2}])
def test_hydra_yaml_rejects_what_we_cannot_serve(tmp_path, bad):
    (tmp_path / "hydra.yaml").write_text(yaml.safe_dump(hydra_config(**bad)))
    with pytest.raises(ValueError, match="hydra.yaml"):
        DinoWMConfig.from_yaml(tmp_path / "hydra.yaml")


def test_latest_epoch_unless_configured(dino_folder, dino_src):
    from tests.backends.conftest import save_checkpoint

    save_checkpoint(dino_folder, 10)
    assert find_checkpoint(dino_folder).name == "model_10.pth"        # numerically, not 2 > 10
    assert find_checkpoint(dino_folder, epoch=1).name == "model_1.pth"
    with pytest.raises(FileNotFoundError, match="epoch 7"):
        find_checkpoint(dino_folder, epoch=7)


def test_norm_stats_sources(dino_folder, tmp_path):
    cfg = DinoWMConfig.from_yaml(dino_folder / "hydra.yaml")
    assert load_norm_stats(dino_folder, cfg).action_std == STATS["action_std"]
    other = tmp_path / "stats.json"
    other.write_text(json.dumps({**STATS, "action_mean": [0, 0, 0, 0]}))
    assert load_norm_stats(dino_folder, cfg, other).action_mean == [0, 0, 0, 0]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert load_norm_stats(empty, DinoWMConfig(norm_stats=STATS)).proprio_std == STATS["proprio_std"]
    assert load_norm_stats(empty, DinoWMConfig(normalize_action=False)) == NormStats()
    with pytest.raises(FileNotFoundError, match="norm_stats.json"):
        load_norm_stats(empty, DinoWMConfig())


def test_frameskip_actions_are_normalised_then_repeated():
    stats = NormStats(**STATS)
    plans = np.array([[[0.6, 0.4, 0.5, 1.0], [0.1, -0.1, 0.2, 0.5]]], np.float32)       # 1,2,4
    hist = history_actions(plans, np.array([0.0, 0.0, 0.1, 0.0], np.float32), n_obs=3)  # 1,2,4
    assert np.allclose(hist, [[[0.0, 0.0, 0.1, 0.0]] * 2])
    assert np.allclose(history_actions(plans, None, 2), plans[:, :1])
    acts = dino_actions(plans, hist, stats, frameskip=3)
    assert acts.shape == (1, 4, 12)
    first = (plans[0, 0] - np.array(STATS["action_mean"])) / np.array(STATS["action_std"])
    assert np.allclose(acts[0, 2], np.tile(first, 3)) and np.allclose(acts[0, 3], 0)


# ---- the rollout under our contract ------------------------------------------------------------
@pytest.mark.parametrize("n_obs", [1, NUM_HIST])
def test_rollout_maps_to_the_contract(dino_folder, dino_src, n_obs):
    backend = load_backend(settings_for(dino_folder, dino_src, dino_folder))
    assert isinstance(backend, DinoWMWorldModel) and backend.max_history == NUM_HIST
    obs = np.zeros((n_obs, IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
    obs[-1] = 255
    plans = np.random.default_rng(0).uniform(0, 0.3, (2, 4, 4)).astype(np.float32)
    proprio = np.array([0.0, 0.1, 0.2, 1.0], np.float32)
    out = backend.rollout(obs, plans, proprio)
    assert out["frames"].shape == (2, 4, IMAGE_SIZE, IMAGE_SIZE, 3) and out["frames"].dtype == np.uint8
    assert (out["frames"] == 128).all()                        # the stand-in decodes zeros: mid-grey
    assert out["latents"].shape == (2, 4, 4, 8) and out["obs_latent"].shape == (4, 8)
    call = backend.wm.calls[-1]
    visual, act = call["obs_0"]["visual"], call["act"]
    assert visual.shape == (2, n_obs, 3, IMG, IMG)
    assert float(visual[0, -1].min()) == 1.0 and (n_obs == 1 or float(visual[0, 0].max()) == -1.0)
    assert act.shape == (2, n_obs - 1 + 4, 4 * FRAMESKIP)
    norm = (plans - np.array(STATS["action_mean"])) / np.array(STATS["action_std"])
    assert np.allclose(act[:, n_obs - 1:].numpy(), np.tile(norm, (1, 1, FRAMESKIP)), atol=1e-5)
    assert np.allclose(call["obs_0"]["proprio"].numpy(), [0.0, 0.0, 0.0, 1.0])      # (p - mean) / std


def test_serving_returns_a_rollout_response(dino_folder, dino_src):
    from shared.contracts import RolloutRequest
    from shared.tensors import encode_array
    from services.world_model.serving import WorldModelServing

    backend = load_backend(settings_for(dino_folder, dino_src, dino_folder))
    request = RolloutRequest(observations=encode_array(np.zeros((2, IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)),
                             plans=encode_array(np.full((3, 5, 4), 0.1, np.float32)), return_latents=True)
    response = WorldModelServing(backend).rollout(request)
    assert response.frames.shape == [3, 5, IMAGE_SIZE, IMAGE_SIZE, 3] and response.model == "dino_wm:run@2"
    assert response.latents.shape == [3, 5, 4, 8]


def test_decoder_trained_apart_loads_from_inside_the_folder(dino_folder, dino_src):
    import models.standin as standin

    from tests.backends.conftest import save_checkpoint

    for p in (dino_folder / "checkpoints").glob("*.pth"):
        p.unlink()
    save_checkpoint(dino_folder, 4, with_decoder=False)
    torch.save({"decoder": standin.Decoder(IMG)}, dino_folder / "decoder.pth")
    (dino_folder / "hydra.yaml").write_text(yaml.safe_dump(hydra_config(env={"name": "kitchen", "decoder_path": "decoder.pth"})))
    backend = load_backend(settings_for(dino_folder, dino_src, dino_folder))
    assert isinstance(backend.wm.decoder, standin.Decoder)
    (dino_folder / "hydra.yaml").write_text(yaml.safe_dump(hydra_config(env={"name": "kitchen", "decoder_path": "../decoder.pth"})))
    with pytest.raises(UntrustedCheckpoint, match="outside"):
        load_backend(settings_for(dino_folder, dino_src, dino_folder))


def test_refuses_encoders_of_other_action_sizes(dino_folder, dino_src):
    (dino_folder / "hydra.yaml").write_text(yaml.safe_dump(hydra_config(frameskip=3)))
    with pytest.raises(ValueError, match="action_encoder takes 8-d"):
        load_backend(settings_for(dino_folder, dino_src, dino_folder))


def test_dinov2_recreated_from_a_local_hub_cache(dino_folder, dino_src, tmp_path):
    """No encoder in the checkpoint: DINOv2 comes from a torch-hub cache dir, weights via weights_only."""
    from tests.backends.conftest import save_checkpoint

    hub = tmp_path / "hub"
    (hub / "facebookresearch_dinov2_main").mkdir(parents=True)
    (hub / "facebookresearch_dinov2_main" / "hubconf.py").write_text(
        "import torch\nfrom torch import nn\n\n"
        "class Tiny(nn.Module):\n"
        "    num_features, patch_size = 8, 14\n"
        "    def __init__(self):\n        super().__init__()\n        self.proj = nn.Linear(3, 8)\n"
        "    def forward_features(self, x):\n"
        "        t = nn.functional.adaptive_avg_pool2d(x, 2).flatten(2).transpose(1, 2)\n"
        "        return {'x_norm_patchtokens': self.proj(t), 'x_norm_clstoken': self.proj(t.mean(1))}\n\n"
        "def dinov2_vits14(pretrained=True, **kwargs):\n    assert not pretrained\n    return Tiny()\n")
    (hub / "checkpoints").mkdir()
    state = {"proj.weight": torch.full((8, 3), 0.5), "proj.bias": torch.zeros(8)}
    torch.save(state, hub / "checkpoints" / "dinov2_vits14_pretrain.pth")
    for p in (dino_folder / "checkpoints").glob("*.pth"):
        p.unlink()
    save_checkpoint(dino_folder, 3, with_encoder=False)
    settings = settings_for(dino_folder, dino_src, dino_folder).model_copy(update={"world_model_dinov2_path": hub})
    backend = load_backend(settings)
    assert torch.equal(backend.wm.encoder.base_model.proj.weight, state["proj.weight"])
    out = backend.rollout(np.zeros((1, IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8), np.zeros((1, 2, 4), np.float32), None)
    assert out["frames"].shape == (1, 2, IMAGE_SIZE, IMAGE_SIZE, 3)
    with pytest.raises(ValueError, match="REOI_WORLD_MODEL_DINOV2_PATH"):
        load_backend(settings_for(dino_folder, dino_src, dino_folder))


@pytest.mark.skipif(not os.environ.get("REOI_TEST_DINO_WM_PATH"),
                    reason="REOI_TEST_DINO_WM_PATH (a real DINO-WM output folder, trusted) is not set")
def test_real_checkpoint():
    """Also needs REOI_WORLD_MODEL_DINO_WM_SRC and, without a saved encoder, REOI_WORLD_MODEL_DINOV2_PATH."""
    folder = Path(os.environ["REOI_TEST_DINO_WM_PATH"])
    settings = Settings(world_model_backend="dino_wm", world_model_checkpoint=folder, world_model_trust_pickle=folder)
    backend = load_backend(settings)
    obs = np.random.default_rng(0).integers(0, 256, (1, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    out = backend.rollout(obs, np.full((2, 3, 4), 0.1, np.float32), np.zeros(4, np.float32))
    assert out["frames"].shape == (2, 3, IMAGE_SIZE, IMAGE_SIZE, 3)
    assert out["latents"].shape[:2] == (2, 3) and out["obs_latent"].shape == out["latents"].shape[2:]


# ---- patch novelty (its own bank, built the same way) -------------------------------------------
def test_encode_patches_gives_the_encoder_grid_and_a_bank_builds_on_it(dino_folder, dino_src, tmp_path):
    from services.world_model.novelty import NoveltyBank
    from services.world_model.novelty_build import BankConfig, build_bank
    from services.world_model.serving import novelty_map

    backend = load_backend(settings_for(dino_folder, dino_src, dino_folder))
    frames = np.random.default_rng(0).integers(0, 256, (3, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    patches = backend.encode_patches(frames)
    assert patches.shape == (3, 2, 2, 8) and patches.dtype == np.float32       # the stand-in: 2x2 patches, 8-d
    bank = build_bank(backend, BankConfig(scenes=2, seed=0, calib_scenes=2, calib_seed=100, size=10), log=lambda *_: None)
    assert bank.grid == (2, 2) and bank.dim == 8 and bank.meta["backend"] == "dino_wm"
    bank.save(dino_folder)
    assert isinstance(NoveltyBank.load(dino_folder), NoveltyBank)
    grid = novelty_map(backend, dino_folder, frames[0])
    assert grid.shape == (2, 2) and np.isfinite(grid).all()
