"""DINO-WM's frozen DINOv2 encoder, re-created from local files (no hub download at run time).

DINO-WM does not save the frozen encoder (train_encoder: false); its `models.dino.DinoV2Encoder`
fetches it with torch.hub from the network. `LocalDinoV2Encoder` has the same attributes (name,
feature_key, emb_dim, patch_size, latent_ndim) and forward (B,3,h,w in DINO-WM's [-1,1] scale ->
B,P,D patch tokens, or B,1,D for the CLS key), so VWorldModel uses it unchanged. The backbone comes
from `dinov2_path`, either a dinov2 checkout (hubconf.py at its top) or a torch-hub cache dir
(holding facebookresearch_dinov2_main/ and checkpoints/); its weights are a plain state dict,
loaded with weights_only=True from `weights` or the cache's checkpoints/<name>_pretrain.pth.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

HUB_REPO_DIR = "facebookresearch_dinov2_main"


class LocalDinoV2Encoder(nn.Module):
    def __init__(self, name: str, feature_key: str, base_model: nn.Module):
        super().__init__()
        if feature_key not in ("x_norm_patchtokens", "x_norm_clstoken"):
            raise ValueError(f"invalid DINOv2 feature key {feature_key!r}")
        self.name = name
        self.feature_key = feature_key
        self.base_model = base_model
        self.emb_dim = base_model.num_features
        self.patch_size = base_model.patch_size
        self.latent_ndim = 2 if feature_key == "x_norm_patchtokens" else 1

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: B,3,h,w -> B,P,D (patch tokens) or B,1,D (CLS token)."""
        emb = self.base_model.forward_features(x)[self.feature_key]
        return emb.unsqueeze(1) if self.latent_ndim == 1 else emb


def dinov2_dirs(dinov2_path: Path) -> tuple[Path, Path | None]:
    """-> (repo dir with hubconf.py, torch-hub checkpoints dir or None) for a checkout or a hub cache."""
    path = Path(dinov2_path)
    if (path / "hubconf.py").exists():
        return path, path.parent / "checkpoints" if (path.parent / "checkpoints").is_dir() else None
    if (path / HUB_REPO_DIR / "hubconf.py").exists():
        return path / HUB_REPO_DIR, path / "checkpoints"
    raise FileNotFoundError(f"{path}: neither a dinov2 checkout (hubconf.py) nor a torch-hub cache ({HUB_REPO_DIR}/)")


def build_dinov2_encoder(encoder_cfg: dict, dinov2_path: Path | None, weights: Path | None = None) -> LocalDinoV2Encoder:
    """encoder_cfg: hydra.yaml's `encoder:` (name, feature_key) -> the frozen encoder, in eval mode."""
    name = str(encoder_cfg.get("name", "dinov2_vits14"))
    target = str(encoder_cfg.get("_target_", "models.dino.DinoV2Encoder"))
    if "dino" not in target.lower():
        raise ValueError(f"hydra.yaml encoder {target} was not saved in the checkpoint and is not DINOv2: cannot re-create it")
    if dinov2_path is None:
        raise ValueError("the checkpoint has no encoder: set REOI_WORLD_MODEL_DINOV2_PATH to a local dinov2 "
                         "checkout or torch-hub cache dir to re-create the frozen DINOv2")
    repo_dir, ckpt_dir = dinov2_dirs(dinov2_path)
    if weights is None:
        candidates = [ckpt_dir / f"{name}_pretrain.pth"] if ckpt_dir is not None else []
        weights = next((c for c in candidates if c.exists()), None)
        if weights is None:
            raise FileNotFoundError(f"no {name}_pretrain.pth beside {repo_dir}; set REOI_WORLD_MODEL_DINOV2_WEIGHTS")
    base = torch.hub.load(str(repo_dir), name, source="local", pretrained=False)
    base.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
    encoder = LocalDinoV2Encoder(name, str(encoder_cfg.get("feature_key", "x_norm_patchtokens")), base)
    for p in encoder.parameters():
        p.requires_grad_(False)
    return encoder.eval()
