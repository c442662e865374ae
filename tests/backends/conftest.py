"""Fixtures of the backend tests: a stand-in dino_wm checkout and a DINO-WM training output folder."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

from tests.backends.dino_wm_standin import write_standin_source

IMG = 32          # the stand-in's img_size (real DINO-WM: 224)
FRAMESKIP = 2
NUM_HIST = 3
STATS = {"action_mean": [0.1, -0.1, 0.2, 0.5], "action_std": [0.5, 0.25, 0.1, 0.5],
         "proprio_mean": [0.0, 0.1, 0.2, 0.0], "proprio_std": [1.0, 0.5, 0.25, 1.0]}


def hydra_config(**overrides) -> dict:
    cfg = {"img_size": IMG, "frameskip": FRAMESKIP, "num_hist": NUM_HIST, "num_pred": 1, "concat_dim": 1,
           "action_emb_dim": 5, "proprio_emb_dim": 3, "num_action_repeat": 1, "num_proprio_repeat": 1,
           "has_decoder": True, "normalize_action": True,
           "encoder": {"_target_": "models.dino.DinoV2Encoder", "name": "dinov2_vits14", "feature_key": "x_norm_patchtokens"},
           "model": {"_target_": "models.visual_world_model.VWorldModel", "image_size": IMG, "num_hist": NUM_HIST,
                     "num_pred": 1, "train_encoder": False, "train_predictor": True, "train_decoder": True},
           "env": {"name": "kitchen", "decoder_path": None}}
    cfg.update(overrides)
    return cfg


@pytest.fixture
def dino_src(tmp_path):
    """A stand-in dino_wm checkout on sys.path (removed again afterwards, with its modules)."""
    src = write_standin_source(tmp_path / "dino_wm")
    sys.path.insert(0, str(src))
    yield src
    while str(src.resolve()) in sys.path:
        sys.path.remove(str(src.resolve()))
    if str(src) in sys.path:
        sys.path.remove(str(src))
    for name in [m for m in sys.modules if m == "models" or m.startswith("models.")]:
        del sys.modules[name]


def save_checkpoint(folder: Path, epoch: int, with_encoder: bool = True, with_decoder: bool = True) -> Path:
    import torch

    from models.standin import Decoder, Embedding, Encoder, Predictor  # the stand-in checkout's

    encoder = Encoder(emb_dim=8)
    dim = 8 + 3 + 5
    payload = {"epoch": epoch, "predictor": Predictor(dim), "decoder": Decoder(IMG),
               "action_encoder": Embedding(4 * FRAMESKIP, 5), "proprio_encoder": Embedding(4, 3)}
    if with_encoder:
        payload["encoder"] = encoder
    if not with_decoder:
        del payload["decoder"]
    (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
    path = folder / "checkpoints" / f"model_{epoch}.pth"
    torch.save(payload, path)
    return path


@pytest.fixture
def dino_folder(tmp_path, dino_src):
    """A DINO-WM output folder: hydra.yaml, checkpoints/model_{1,2}.pth, norm_stats.json."""
    folder = tmp_path / "outputs" / "2026-12-01" / "run"
    folder.mkdir(parents=True)
    (folder / "hydra.yaml").write_text(yaml.safe_dump(hydra_config()))
    (folder / "norm_stats.json").write_text(json.dumps(STATS))
    save_checkpoint(folder, 1)
    save_checkpoint(folder, 2)
    return folder
