"""Training config for `reoi train world-model`: a dataclass validated in __post_init__, loadable from JSON/YAML.

A config file has two sections: `model` (WorldModelConfig fields) and `train` (TrainConfig fields).
Deviations from the paper's DINO-WM table (ours is a small encoder trained from scratch on CPU, 64x64):
encoder_lr 1e-3 (DINO-WM: 1e-6 on a frozen-ish pretrained DINOv2), decoder_lr 1e-3 (2e-5), batch_size 32 (64),
a time budget instead of 300 epochs, and pixel losses on decoded predictions plus a K-step rollout loss.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from services.world_model.model.config import WorldModelConfig


@dataclass
class TrainConfig:
    seed: int = 0
    epochs: int | None = None  # stop after this many epochs ...
    minutes: float | None = 28.0  # ... or after this much wall time (whichever is set; both: the first reached)
    batch_size: int = 32
    steps_per_epoch: int | None = None  # None: windows_per_epoch / batch_size
    encoder_lr: float = 1e-3
    decoder_lr: float = 1e-3
    predictor_lr: float = 5e-4
    action_encoder_lr: float = 5e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05
    grad_clip: float = 1.0
    ae_fraction: float = 0.0  # first part of the budget: encoder/decoder only, as an autoencoder on single frames
    ae_batch_frames: int = 64
    freeze_encoder_after_ae: bool = True  # then the encoder is a fixed (pretrained) feature map, as DINO-WM's DINOv2
    init_from: str | None = None  # fine-tune: start from this checkpoint folder's weights, model config and norm
    # stats (no autoencoder phase: its encoder counts as pretrained and is frozen when freeze_encoder_after_ae)
    init_overrides: dict = field(default_factory=dict)  # model fields changed on top of init_from's config, e.g.
    # {"spatial_features": 3}: tensors that grow in their last (input) dim keep the old weights, new inputs start at 0
    rollout_steps: int = 3  # K: autoregressive steps per window (1 = DINO-WM's teacher-forced step only)
    p_pad: float = 0.35
    p_infer: float = 0.5
    p_motion: float = 0.0  # share of unpadded windows drawn in proportion to how much their frames change
    p_event: float = 0.0  # share of unpadded windows drawn among those with a grasp attempt or release (train_data.gripper_events)
    w_latent: float = 1.0
    w_proprio: float = 0.1
    w_recon: float = 1.0
    recon_frames: int = 2  # frames per window (random, shared by the batch) in the reconstruction loss
    w_pred_pixel: float = 1.0
    pred_pixel_frames: int | None = None  # predicted frames per window decoded for the pixel losses (None: all)
    w_motion: float = 0.0  # MSE on the pixels that change between frames (the moving arm), see losses.motion_loss
    motion_with_predicted: bool = False  # the motion loss also covers pixels the prediction changes (hallucinated motion)
    w_target: float = 0.0  # MSE where truth or prediction shows the task object (losses.target_loss)
    target_channel: int = 1  # ... recognised as pixels whose channel (1 = green: the pepper) dominates
    target_margin: float = 0.15  # ... the other two by this much (0-1 units)
    ssim_weight: float = 0.2
    save_every_x_epoch: int = 1
    reconstruct_every_x_batch: int = 200
    num_reconstruct_samples: int = 4
    val_episodes: int = 32
    val_steps: int = 8
    threads: int = 2

    def __post_init__(self) -> None:
        if self.epochs is None and self.minutes is None:
            raise ValueError("set epochs or minutes")
        if self.epochs is not None and self.epochs < 1:
            raise ValueError("epochs must be >= 1")
        if self.minutes is not None and self.minutes <= 0:
            raise ValueError("minutes must be > 0")
        if self.batch_size < 1 or self.rollout_steps < 1 or self.threads < 1:
            raise ValueError("batch_size, rollout_steps and threads must be >= 1")
        if not all(0 <= p <= 1 for p in (self.p_pad, self.p_infer, self.p_motion, self.p_event)) or not 0 <= self.ae_fraction < 1:
            raise ValueError("p_pad, p_infer, p_motion, p_event and ae_fraction must be in [0, 1]")
        if self.target_channel not in (0, 1, 2) or not 0 < self.target_margin < 1:
            raise ValueError("target_channel must be 0, 1 or 2 and target_margin in (0, 1)")
        if self.p_motion + self.p_event > 1:
            raise ValueError("p_motion + p_event must be <= 1 (both are shares of the unpadded windows)")
        if min(self.encoder_lr, self.decoder_lr, self.predictor_lr, self.action_encoder_lr) < 0:
            raise ValueError("learning rates must be >= 0")


@dataclass
class RunConfig:
    model: WorldModelConfig = field(default_factory=WorldModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        return {"model": self.model.to_dict(), "train": dataclasses.asdict(self.train)}

    @classmethod
    def from_dict(cls, data: dict) -> "RunConfig":
        unknown = set(data) - {"model", "train"}
        if unknown:
            raise ValueError(f"unknown config sections: {sorted(unknown)}")
        known = {f.name for f in dataclasses.fields(TrainConfig)}
        bad = set(data.get("train", {})) - known
        if bad:
            raise ValueError(f"unknown train config keys: {sorted(bad)}")
        return cls(model=WorldModelConfig.from_dict(data.get("model", {})), train=TrainConfig(**data.get("train", {})))

    @classmethod
    def load(cls, path: Path) -> "RunConfig":
        text = Path(path).read_text()
        if str(path).endswith((".yaml", ".yml")):
            import yaml

            return cls.from_dict(yaml.safe_load(text) or {})
        return cls.from_dict(json.loads(text))
