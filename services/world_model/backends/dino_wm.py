"""The DINO-WM backend: a dino_wm training output folder served under our RolloutResponse contract.

Conventions mapped (dino_wm's datasets, preprocessor.py and models/visual_world_model.py):
  images    ours N_h,64,64,3 uint8 -> /255, bilinear to img_size (224), (x - 0.5) / 0.5 -> [-1, 1];
            VWorldModel itself resizes to img_size // 16 * 14 (196) for DINOv2's 14 px patches.
  actions   normalised per 4-d action with the dataset's stats, then each of our steps is one
            world-model step whose frameskip sub-actions all hold that waypoint: the action repeated
            frameskip times and concatenated (dino_wm's "(n f) d -> n (f d)").
  history   act passed to VWorldModel.rollout is n_obs + T - 1 long: the actions of the n_obs history
            frames (the last is our plan's first action; the earlier ones, not in our contract, hold
            the last proprio's waypoint, or the plan's first action without proprio), then the rest
            of the plan. Proprio (normalised) is the request's for every history frame, or the
            stats' mean (normalised zero) when the request has none.
  outputs   rollout -> z_obses; VWorldModel.decode_obs -> B,n_obs+T,3,img_size,img_size in [-1,1];
            frames are the last T, resized (antialiased) to the spec's camera H,W; latents the last T visual
            latents (B,T,P,D: 196 x 384 for ViT-S/14); obs_latent the last history frame's (P,D).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

from shared.settings import get_settings
from shared.spec import TaskSpec, spec_of

from services.world_model.backends.base import WorldModelBackend
from services.world_model.backends.dino_wm_folder import (
    CONFIG_FILE, DinoWMConfig, find_checkpoint, load_norm_stats, load_pickled, load_pickled_checkpoint,
)
from services.world_model.model.config import NormStats


def add_source(src: Path | None) -> Path:
    """Puts the dino_wm checkout first on sys.path (its pickles name classes like models.vit.ViTPredictor)."""
    if src is None:
        raise ValueError("set REOI_WORLD_MODEL_DINO_WM_SRC to a local dino_wm checkout (its models/ unpickle the checkpoint)")
    src = Path(src).resolve()
    if not (src / "models").is_dir():
        raise FileNotFoundError(f"{src} is not a dino_wm checkout (no models/ folder)")
    if str(src) not in sys.path:
        sys.path.insert(0, str(src))
    return src


def import_class(dotted: str):
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def dino_actions(plans: np.ndarray, history: np.ndarray, stats: NormStats, frameskip: int) -> np.ndarray:
    """plans: B,T,4 raw, history: B,H,4 raw (H = n_obs - 1) -> B,H+T,4*frameskip normalised, each step's
    action repeated frameskip times (a waypoint held over the skipped frames)."""
    acts = np.concatenate([history, plans], axis=1).astype(np.float32)
    mean, std = np.asarray(stats.action_mean, np.float32), np.asarray(stats.action_std, np.float32)
    return np.tile((acts - mean) / std, (1, 1, frameskip))


def history_actions(plans: np.ndarray, proprio: np.ndarray | None, n_obs: int) -> np.ndarray:
    """-> B,n_obs-1,A: the unknown actions between history frames: the last proprio as a waypoint
    (kitchen: x, y, z, closed) if given and of the action's dim, else the plan's first action."""
    usable = proprio is not None and np.shape(proprio)[-1:] == plans.shape[-1:]
    held = np.broadcast_to(proprio, plans[:, :1].shape) if usable else plans[:, :1]
    return np.repeat(held, n_obs - 1, axis=1).astype(np.float32)


class DinoWMWorldModel(WorldModelBackend):
    name = "dino_wm"

    def __init__(self, wm, cfg: DinoWMConfig, stats: NormStats, device: str = "cpu",
                 checkpoint: Path | None = None, model_name: str = "dino_wm", spec: TaskSpec | None = None):
        """wm: a dino_wm VWorldModel (or anything with its rollout/decode_obs) already on `device`; `spec` (default:
        settings.spec) gives the action and proprio dims and the frame size answered."""
        import torch

        self._torch = torch
        self.wm = wm
        wm.eval()                         # dino_wm's VWorldModel.eval() returns None, not the module
        self.cfg = cfg
        self.stats = stats
        self.device = torch.device(device)
        self.checkpoint = checkpoint      # the trust region, if built for this model, lives here
        self.max_history = cfg.num_hist
        self._model = model_name
        spec = spec or spec_of(get_settings())
        self.action_dim, self.proprio_dim, self.image_shape = spec.action.dim, spec.proprio.dim, spec.image_shape
        if (len(stats.action_mean), len(stats.proprio_mean)) != (self.action_dim, self.proprio_dim):
            raise ValueError(f"norm stats have {len(stats.action_mean)}-d actions and {len(stats.proprio_mean)}-d proprio; "
                             f"spec {spec.name!r} has {self.action_dim} and {self.proprio_dim}")
        for part, want in (("action_encoder", self.action_dim * cfg.frameskip), ("proprio_encoder", self.proprio_dim)):
            got = getattr(getattr(wm, part, None), "in_chans", want)
            if got != want:
                raise ValueError(f"{part} takes {got}-d inputs; ours are {want}-d "
                                 f"({self.action_dim}-d actions x frameskip {cfg.frameskip}, {self.proprio_dim}-d proprio)")

    @property
    def model(self) -> str:
        return self._model

    @classmethod
    def from_settings(cls, settings) -> "DinoWMWorldModel":
        return cls.from_folder(
            settings.world_model_checkpoint, settings.world_model_trust_pickle, settings.world_model_dino_wm_src,
            epoch=settings.world_model_dino_wm_epoch, dinov2_path=settings.world_model_dinov2_path,
            dinov2_weights=settings.world_model_dinov2_weights, stats_file=settings.world_model_dino_wm_stats,
            device=settings.torch_device, threads=settings.world_model_torch_threads or settings.torch_threads,
            spec=spec_of(settings))

    @classmethod
    def from_folder(cls, folder: Path, trusted: Path | str | None, src: Path | None, epoch: int | None = None,
                    dinov2_path: Path | None = None, dinov2_weights: Path | None = None,
                    stats_file: Path | None = None, device: str = "cpu", threads: int = 1,
                    spec: TaskSpec | None = None) -> "DinoWMWorldModel":
        import torch

        from services.world_model.backends.dino_wm_encoder import build_dinov2_encoder

        torch.set_num_threads(threads)
        folder = Path(folder)
        cfg = DinoWMConfig.from_yaml(folder / CONFIG_FILE)
        spec = spec or spec_of(get_settings())
        stats = load_norm_stats(folder, cfg, stats_file, spec.action.dim, spec.proprio.dim)
        path = find_checkpoint(folder, epoch)
        add_source(src)
        parts = load_pickled_checkpoint(path, folder, trusted, device)
        if "decoder" not in parts:
            if not cfg.decoder_path:
                raise ValueError(f"{path} has no decoder and hydra.yaml names no env.decoder_path")
            decoder = load_pickled(folder / cfg.decoder_path, folder, trusted, device)
            parts["decoder"] = decoder["decoder"] if isinstance(decoder, dict) and "decoder" in decoder else decoder
        encoder = parts.get("encoder") or build_dinov2_encoder(cfg.encoder, dinov2_path, dinov2_weights)
        target, kwargs = cfg.model_kwargs()
        wm = import_class(target)(encoder=encoder.to(device), predictor=parts["predictor"], decoder=parts["decoder"],
                                  action_encoder=parts["action_encoder"], proprio_encoder=parts["proprio_encoder"], **kwargs)
        name = f"dino_wm:{folder.resolve().name}@{parts.get('epoch', path.stem.removeprefix('model_'))}"
        return cls(wm.to(device), cfg, stats, device=device, checkpoint=folder, model_name=name, spec=spec)

    # ---- conversions ----------------------------------------------------------------------------
    def to_visual(self, observations: np.ndarray, batch: int):
        """N_h,H,W,3 uint8 -> B,N_h,3,S,S float in [-1,1] at S = img_size (shared by the B plans)."""
        F = self._torch.nn.functional
        from services.torch_device import upload

        x = upload(np.asarray(observations), self.device).permute(0, 3, 1, 2).float() / 255
        if tuple(x.shape[-2:]) != (self.cfg.img_size,) * 2:    # frames at the checkpoint's native size pass as they are
            x = F.interpolate(x, size=(self.cfg.img_size,) * 2, mode="bilinear", align_corners=False, antialias=True)
        return ((x - 0.5) / 0.5).unsqueeze(0).expand(batch, -1, -1, -1, -1)

    def to_frames(self, visual):
        """B,T,3,S,S float in [-1,1] -> B,T,H,W,3 uint8 tensor (the spec's camera), on the device."""
        F = self._torch.nn.functional
        b, t = visual.shape[:2]
        x = (visual.flatten(0, 1).float().clamp(-1, 1) + 1) / 2
        if tuple(x.shape[-2:]) != tuple(self.image_shape):
            x = F.interpolate(x, size=self.image_shape, mode="bilinear", align_corners=False, antialias=True)
        x = (x * 255).round().clamp(0, 255).to(self._torch.uint8).permute(0, 2, 3, 1)
        return x.unflatten(0, (b, t))

    def rollout(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None) -> dict[str, np.ndarray]:
        torch = self._torch
        b, t = plans.shape[:2]
        n = len(observations)
        mean, std = np.asarray(self.stats.proprio_mean, np.float32), np.asarray(self.stats.proprio_std, np.float32)
        raw_proprio = mean if proprio is None else np.asarray(proprio, np.float32)
        prop = np.broadcast_to((raw_proprio - mean) / std, (b, n, self.proprio_dim))
        acts = dino_actions(plans, history_actions(plans, proprio, n), self.stats, self.cfg.frameskip)
        from services.torch_device import to_host, upload

        with torch.inference_mode():
            obs_0 = {"visual": self.to_visual(observations, b), "proprio": upload(prop, self.device)}
            z_obses, _ = self.wm.rollout(obs_0, upload(acts, self.device))
            decoded, _ = self.wm.decode_obs(z_obses)
            visual = decoded["visual"]
            if visual.shape[1] != n + t:
                raise RuntimeError(f"DINO-WM rolled out {visual.shape[1]} frames, expected {n} history + {t} predicted")
            latents = z_obses["visual"]
            return to_host({                                                         # one host/device sync
                "frames": self.to_frames(visual[:, n:]),                             # B,T,H,W,3 uint8
                "latents": latents[:, n:].float(),                                   # B,T,P,D
                "obs_latent": latents[0, n - 1].float(),                             # P,D
            })

    def encode_patches(self, observations: np.ndarray) -> np.ndarray:
        """The encoder's patches of each frame (DINOv2: 14x14 grid of 384-d tokens at 196 px), through
        VWorldModel's own encoder_transform when it has one (dino_wm resizes to img_size // 16 * 14)."""
        torch = self._torch
        n = len(observations)
        with torch.inference_mode():
            x = self.to_visual(observations, 1)[0]                                  # N,3,S,S in [-1,1]
            transform = getattr(self.wm, "encoder_transform", None)
            z = self.wm.encoder(transform(x) if callable(transform) else x)          # N,P,D
        p = z.shape[1]
        side = int(round(p ** 0.5))
        if side * side != p:
            raise RuntimeError(f"the DINO-WM encoder gave {p} patches, not a square grid")
        from services.torch_device import to_host

        return to_host({"z": z.reshape(n, side, side, -1).float()})["z"]
