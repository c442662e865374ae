"""ViT predictor over the patch tokens of `num_hist` frames with frame-causal attention (DINO-WM's ViTPredictor).

A token of frame t attends to every patch of frames <= t; the output at frame t is the prediction of
frame t+1's tokens (num_pred=1), so one forward pass gives `num_hist` teacher-forced predictions.
Deviation from DINO-WM: tokens are projected to a `pred_width` transformer and back (our token dim,
D+20, is too small to attend with), and with `residual_pred` the output is a delta on the current
frame's visual+proprio features, so a static background is the easy default.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from services.world_model.model.config import WorldModelConfig


def frame_causal_mask(num_frames: int, num_patches: int) -> torch.Tensor:
    """bool N,N with N = num_frames * num_patches; mask[i, j] is True where token i may attend token j."""
    frame = torch.arange(num_frames).repeat_interleave(num_patches)
    return frame[None, :] <= frame[:, None]


def frame_causal_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, patches: int, first_frame: int = 0) -> torch.Tensor:
    """q: B,h,Nq,d (the queries of frames first_frame..T-1), k, v: B,h,N,d with N = T * patches
    -> B,h,Nq,d: attention under frame_causal_mask, computed per frame block without a mask (each query
    frame attends the key prefix of frames <= it; faster on CPU than one masked call, same numbers)."""
    frames = k.shape[2] // patches
    outs = []
    for f in range(first_frame, frames):
        rows = slice((f - first_frame) * patches, (f - first_frame + 1) * patches)
        end = (f + 1) * patches
        outs.append(F.scaled_dot_product_attention(q[:, :, rows], k[:, :, :end], v[:, :, :end]))
    return torch.cat(outs, 2) if len(outs) > 1 else outs[0]


class Block(nn.Module):
    """Pre-norm transformer block with frame-causal attention over T frames of `patches` tokens."""

    def __init__(self, width: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(width)
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.norm2 = nn.LayerNorm(width)
        hidden = int(width * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))

    def forward(self, x: torch.Tensor, patches: int, first_frame: int = 0) -> torch.Tensor:
        """x: B,N,W (N = T * patches) -> B,N',W: the outputs of the tokens of frames first_frame.. (N' of them)."""
        b, n, w = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.heads, w // self.heads).permute(2, 0, 3, 1, 4)
        start = first_frame * patches
        att = frame_causal_attention(q[:, :, start:], k, v, patches, first_frame)  # B,h,N',w/h
        x = x[:, start:] + self.proj(att.transpose(1, 2).reshape(b, n - start, w))
        return x + self.mlp(self.norm2(x))


class ViTPredictor(nn.Module):
    """tokens: B,T,P,token_dim (T <= num_hist) -> predicted next-frame features B,T,P,D+proprio_emb_dim."""

    def __init__(self, cfg: WorldModelConfig):
        super().__init__()
        self.num_hist, self.num_patches = cfg.num_hist, cfg.num_patches
        self.out_dim = cfg.latent_dim + cfg.proprio_emb_dim
        self.residual = cfg.residual_pred
        self.in_proj = nn.Linear(cfg.token_dim, cfg.pred_width)
        self.pos_emb = nn.Parameter(torch.randn(1, cfg.num_hist * cfg.num_patches, cfg.pred_width) * 0.02)
        self.blocks = nn.ModuleList(
            Block(cfg.pred_width, cfg.pred_heads, cfg.pred_mlp_ratio) for _ in range(cfg.pred_depth)
        )
        self.norm = nn.LayerNorm(cfg.pred_width)
        self.out_proj = nn.Linear(cfg.pred_width, self.out_dim)
        if self.residual:
            nn.init.zeros_(self.out_proj.weight)
            nn.init.zeros_(self.out_proj.bias)

    def forward(self, tokens: torch.Tensor, last_only: bool = False) -> torch.Tensor:
        """tokens: B,T,P,token_dim -> B,T,P,D+Dp (row t predicts frame t+1), or with `last_only` B,1,P,D+Dp:
        the last row only, the same numbers for less work (the last block computes the last frame's
        queries only; frame-causal attention makes the other rows irrelevant to it)."""
        b, t, p, _ = tokens.shape
        if t > self.num_hist or p != self.num_patches:
            raise ValueError(f"predictor takes <= {self.num_hist} frames of {self.num_patches} patches, got {t}x{p}")
        n = t * p
        x = self.in_proj(tokens.reshape(b, n, -1)) + self.pos_emb[:, :n]
        for i, block in enumerate(self.blocks):
            x = block(x, p, first_frame=t - 1 if last_only and i == len(self.blocks) - 1 else 0)
        rows = 1 if last_only else t
        out = self.out_proj(self.norm(x)).view(b, rows, p, self.out_dim)
        if self.residual:
            out = out + tokens[:, t - rows :, :, : self.out_dim]
        return out
