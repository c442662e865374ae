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


class Block(nn.Module):
    """Pre-norm transformer block; `mask`: bool N,N (True = attend)."""

    def __init__(self, width: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(width)
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.norm2 = nn.LayerNorm(width)
        hidden = int(width * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))

    def forward(self, x: torch.Tensor, mask: torch.Tensor, first_query: int = 0) -> torch.Tensor:
        """x: B,N,W -> B,N-first_query,W: the outputs of tokens first_query.. (all attend to every key they may)."""
        b, n, w = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.heads, w // self.heads).permute(2, 0, 3, 1, 4)
        q, mask, x = q[:, :, first_query:], mask[first_query:], x[:, first_query:]
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # B,h,N',w/h
        x = x + self.proj(att.transpose(1, 2).reshape(b, n - first_query, w))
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
        self.register_buffer("mask", frame_causal_mask(cfg.num_hist, cfg.num_patches), persistent=False)

    def forward(self, tokens: torch.Tensor, last_only: bool = False) -> torch.Tensor:
        """tokens: B,T,P,token_dim -> B,T,P,D+Dp (row t predicts frame t+1), or with `last_only` B,1,P,D+Dp:
        the last row only, the same numbers for less work (the last block computes the last frame's
        queries only; frame-causal attention makes the other rows irrelevant to it)."""
        b, t, p, _ = tokens.shape
        if t > self.num_hist or p != self.num_patches:
            raise ValueError(f"predictor takes <= {self.num_hist} frames of {self.num_patches} patches, got {t}x{p}")
        n = t * p
        x = self.in_proj(tokens.reshape(b, n, -1)) + self.pos_emb[:, :n]
        mask = self.mask[:n, :n]
        for i, block in enumerate(self.blocks):
            x = block(x, mask, first_query=n - p if last_only and i == len(self.blocks) - 1 else 0)
        rows = 1 if last_only else t
        out = self.out_proj(self.norm(x)).view(b, rows, p, self.out_dim)
        if self.residual:
            out = out + tokens[:, t - rows :, :, : self.out_dim]
        return out
