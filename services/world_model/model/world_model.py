"""DINO-WM-shaped world model: encoder -> frame-causal ViT predictor -> decoder.

Token layout (concat_dim=1): every patch token of frame t is [visual_t,p (D) | proprio_emb_t (Dp) | action_emb_t (Da)],
where a_t is the action taken at frame t (it leads to frame t+1). The predictor returns the next frame's
visual and proprio parts; during rollout the predicted proprio embedding (averaged over patches) is fed back
as the next frame's proprio, as DINO-WM does, and the action part is replaced by the next planned action.
Actions/proprio are normalised with training-set stats kept as buffers (and in the config).
"""

from __future__ import annotations

import itertools

import torch
from torch import nn
from torch.nn import functional as F

from services.world_model.model.config import WorldModelConfig
from services.world_model.model.decoder import ConvDecoder
from services.world_model.model.encoders import ConvPatchEncoder, ObservationEncoder, VectorEncoder
from services.world_model.model.predictor import ViTPredictor
from services.world_model.model.spatial import SpatialActionFeatures
from services.world_model.model.substeps import subdivide, substep_counts


class ProprioHead(nn.Module):
    """Estimates normalised proprio from a frame's latents (used when a caller gives no proprio). B,T,P,D -> B,T,4."""

    def __init__(self, cfg: WorldModelConfig, per_patch: int = 8, hidden: int = 64):
        super().__init__()
        self.reduce = nn.Linear(cfg.latent_dim, per_patch)
        self.mlp = nn.Sequential(nn.Linear(cfg.num_patches * per_patch, hidden), nn.SiLU(), nn.Linear(hidden, cfg.proprio_dim))

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.reduce(latents).flatten(2))


class WorldModel(nn.Module):
    def __init__(self, cfg: WorldModelConfig, encoder: ObservationEncoder | None = None):
        super().__init__()
        self.cfg = cfg
        self.encoder = encoder if encoder is not None else ConvPatchEncoder(cfg)
        self.decoder = ConvDecoder(cfg)
        self.action_encoder = VectorEncoder(cfg.action_dim, cfg.action_emb_dim)
        self.spatial = SpatialActionFeatures(cfg) if cfg.spatial_actions else None
        self.proprio_encoder = VectorEncoder(cfg.proprio_dim, cfg.proprio_emb_dim)
        self.proprio_decoder = nn.Linear(cfg.proprio_emb_dim, cfg.proprio_dim)
        self.proprio_head = ProprioHead(cfg)
        self.predictor = ViTPredictor(cfg)
        n = cfg.norm
        for name in ("action_mean", "action_std", "proprio_mean", "proprio_std"):
            self.register_buffer(name, torch.tensor(getattr(n, name), dtype=torch.float32))

    # ---- normalisation -------------------------------------------------------------------------
    def norm_action(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.action_mean) / self.action_std

    def norm_proprio(self, p: torch.Tensor) -> torch.Tensor:
        return (p - self.proprio_mean) / self.proprio_std

    def denorm_proprio(self, p: torch.Tensor) -> torch.Tensor:
        return p * self.proprio_std + self.proprio_mean

    def embed_actions(self, actions: torch.Tensor, start: torch.Tensor | None = None) -> torch.Tensor:
        """actions: B,T,4 raw; start: B,1,3 gripper position when the first action starts (None: at its waypoint)
        -> B,T,Da (DINO-WM's embedding), or B,T,P,Da+S with spatial action features. Each later action starts
        where the previous one's waypoint is."""
        emb = self.action_encoder(self.norm_action(actions))
        if self.spatial is None:
            return emb
        pd = self.cfg.position_dims
        first = actions[:, :1, :pd] if start is None else start
        starts = torch.cat([first, actions[:, :-1, :pd]], 1)
        p = self.cfg.num_patches
        return torch.cat([emb[:, :, None].expand(-1, -1, p, -1), self.spatial(actions, starts)], -1)

    # ---- pieces --------------------------------------------------------------------------------
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: B,T,3,H,W float in [-1,1] -> visual latents B,T,P,D."""
        return self.encoder.encode(obs)

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """latents: B,T,P,D -> images B,T,3,H,W in [-1,1]."""
        return self.decoder(latents)

    def decode_in_chunks(self, latents: torch.Tensor, chunk: int | None = None) -> torch.Tensor:
        """As decode, in passes of chunk..2*chunk-1 frames (of the B*T; None or 0: all at once). On the CPU
        cache-sized passes are faster (1024 frames: 3.4 s at once, 2.6 s in passes of 32) and, at 16 frames or
        more a pass, give the same numbers as one pass (smaller passes differ in the last float bits)."""
        b, t = latents.shape[:2]
        if not chunk or b * t < 2 * chunk:
            return self.decode(latents)
        flat = latents.reshape(1, b * t, *latents.shape[2:])
        parts = [self.decode(part) for part in flat.tensor_split((b * t) // chunk, dim=1)]
        return torch.cat(parts, 1).reshape(b, t, *parts[0].shape[2:])

    def predict(self, visual: torch.Tensor, proprio_emb: torch.Tensor, action_emb: torch.Tensor, last_only: bool = False):
        """One predictor pass over a window of T <= num_hist frames.

        visual: B,T,P,D; proprio_emb: B,T,Dp; action_emb: B,T,Da or B,T,P,Da' (from embed_actions;
        a_t leads frame t -> t+1) -> (visual_next: B,T,P,D, proprio_emb_next: B,T,Dp): row t predicts frame t+1.
        """
        p = visual.shape[2]
        if action_emb.ndim == 3:
            action_emb = action_emb[:, :, None].expand(-1, -1, p, -1)
        tokens = torch.cat([visual, proprio_emb[:, :, None].expand(-1, -1, p, -1), action_emb], -1)
        out = self.predictor(tokens, last_only=last_only)  # last_only: row T-1 only (B,1,...)
        d = self.cfg.latent_dim
        vis = F.layer_norm(out[..., :d], (d,))  # back onto the encoder's normalised latent sphere
        return vis, out[..., d:].mean(2)

    def unroll(self, visual: torch.Tensor, proprio_emb: torch.Tensor, action_emb: torch.Tensor, need_first: bool = True):
        """Teacher-forced first window, then autoregressive steps with a sliding window.

        visual: B,H,P,D and proprio_emb: B,H,Dp of the H = num_hist history frames;
        action_emb: B,H-1+K,Da (actions of the history frames, then the K future actions).
        -> (first_vis: B,H,P,D, first_prop: B,H,Dp: the teacher-forced predictions of frames 1..H,
            vis: B,K,P,D, prop: B,K,Dp: predictions of frames H..H+K-1, the k-th from k-1 predicted frames).
        need_first=False (inference): first_* is the first window's last row only (B,1,...), less work.
        """
        h = visual.shape[1]
        k = action_emb.shape[1] - h + 1
        win_v, win_p = visual, proprio_emb
        outs_v, outs_p, first = [], [], None
        for step in range(k):  # after the first window only the last row is used: last_only
            pv, pp = self.predict(win_v, win_p, action_emb[:, step : step + h], last_only=step > 0 or not need_first)
            if first is None:
                first = (pv, pp)
            outs_v.append(pv[:, -1])
            outs_p.append(pp[:, -1])
            win_v = torch.cat([win_v[:, 1:], pv[:, -1:]], 1)
            win_p = torch.cat([win_p[:, 1:], pp[:, -1:]], 1)
        return first[0], first[1], torch.stack(outs_v, 1), torch.stack(outs_p, 1)

    # ---- inference -----------------------------------------------------------------------------
    def history_inputs(self, obs_history: torch.Tensor, proprio0: torch.Tensor | None,
                       history_actions: torch.Tensor | None = None):
        """Pads the history to num_hist frames and fills in what a caller does not give.

        obs_history: B,Ht,3,H,W in [-1,1] (Ht in 1..num_hist; missing frames repeat the first);
        proprio0: B,4 raw proprio of the latest frame, or None (estimated from its latents);
        history_actions: B,Ht-1,4 raw actions between the history frames, or None: the action of a
        history frame is then taken as the next frame's proprio (the waypoint it reached).
        -> (visual: B,n,P,D, proprio_emb: B,n,Dp, history_action_emb: B,n-1,Da, last_proprio: B,4)
        with n = num_hist; last_proprio is the gripper's x, y, z, closed at the latest frame (where the plan starts).
        """
        b, ht = obs_history.shape[:2]
        n = self.cfg.num_hist
        if not 1 <= ht <= n:
            raise ValueError(f"obs_history must have 1..{n} frames, got {ht}")
        vis = self.encode(obs_history)
        prop = self.denorm_proprio(self.proprio_head(vis))  # B,Ht,proprio_dim
        g = self.cfg.gripper_index
        if g is not None:
            prop[..., g] = (prop[..., g] > 0.5).float()
        if proprio0 is not None:
            prop[:, -1] = proprio0
            if ht == 1:
                prop[:, :] = proprio0[:, None]
        acts = prop[:, 1:].clone()  # B,Ht-1,4: a_k := proprio_{k+1}
        if history_actions is not None:
            acts = history_actions
        idx = [0] * (n - ht) + list(range(ht))
        vis, prop = vis[:, idx], prop[:, idx]
        hold = prop[:, :1].expand(-1, n - ht, -1)  # padded frames: stay where frame 0 is
        acts = torch.cat([hold, acts], 1)
        hist_emb = self.embed_actions(acts, prop[:, :1, : self.cfg.position_dims])
        return vis, self.proprio_encoder(self.norm_proprio(prop)), hist_emb, prop[:, -1]

    @torch.inference_mode()
    def rollout(self, obs_history: torch.Tensor, proprio0: torch.Tensor | None, actions: torch.Tensor,
                history_actions: torch.Tensor | None = None, substep_m: float | None = None,
                segments: list[int] | None = None, decode_chunk: int | None = None,
                count_from: list[torch.Tensor | None] | None = None) -> dict[str, torch.Tensor]:
        """Batched autoregressive rollout: one predictor pass per step (or sub-step) for all B plans.

        obs_history: B,Ht,3,H,W float in [-1,1] (Ht in 1..num_hist); proprio0: B,4 or None;
        actions: B,T,4 raw (x, y, z, g); substep_m: split moves longer than this many metres into
        sub-steps (model/substeps.py; None or 0: one pass per action); segments: sizes (summing to B)
        of independent requests batched together: each gets the sub-steps it would get alone (the
        plans of one request share them), and those with the same sub-steps share the passes; decode_chunk:
        frames decoded at a time (decode_in_chunks); count_from: per segment, None or the whole request's
        plans K,T,4 when the segment is some rows of it (the sub-steps are counted over all K, as the whole
        request's rollout counts them; the rows share the request's history, so its first row's start stands for all)
        -> dict(frames: B,T,H,W,3 uint8 (frames 1..T after each action), latents: B,T,P,D float,
        proprio: B,T,4 raw predicted proprio, obs_latent: B,P,D of the latest frame).
        """
        vis, prop_emb, hist_act, last = self.history_inputs(obs_history, proprio0, history_actions)
        b = actions.shape[0]
        if not substep_m:  # None or 0: one pass per action
            return self._predict_frames(vis, prop_emb, hist_act, last, actions, list(range(actions.shape[1])), decode_chunk)
        bounds = [0, *itertools.accumulate(segments or [b])]
        if bounds[-1] != b:
            raise ValueError(f"segments {segments} do not sum to the batch of {b} plans")
        cfg = self.cfg
        groups: dict[tuple[int, ...], list[int]] = {}
        for n, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
            acts, start = actions[lo:hi], last[lo:hi]
            if count_from is not None and count_from[n] is not None:
                acts = count_from[n]
                start = last[lo:lo + 1].expand(len(acts), -1)
            counts = tuple(substep_counts(acts, start, substep_m, cfg.position_dims, cfg.max_step_m))
            groups.setdefault(counts, []).extend(range(lo, hi))
        parts = []
        for counts, rows in groups.items():
            pick = slice(None) if len(groups) == 1 else torch.tensor(rows, device=actions.device)
            sub, keep = subdivide(actions[pick], last[pick], substep_m, list(counts), dims=cfg.position_dims,
                                  gripper=cfg.gripper_index, max_step=cfg.max_step_m)
            parts.append((rows, self._predict_frames(vis[pick], prop_emb[pick], hist_act[pick], last[pick], sub, keep,
                                                       decode_chunk)))
        if len(parts) == 1:
            return parts[0][1]
        order = torch.tensor([r for rows, _ in parts for r in rows], device=actions.device).argsort()
        return {k: torch.cat([out[k] for _, out in parts])[order] for k in parts[0][1]}

    def _predict_frames(self, vis: torch.Tensor, prop_emb: torch.Tensor, hist_act: torch.Tensor, last: torch.Tensor,
                        sub_actions: torch.Tensor, keep: list[int], decode_chunk: int | None = None) -> dict[str, torch.Tensor]:
        """history_inputs' outputs, the (sub-)actions B,S,A predicted in turn and the T indices of the plan's
        steps in S -> rollout's dict."""
        act_emb = torch.cat([hist_act, self.embed_actions(sub_actions, last[:, None, : self.cfg.position_dims])], 1)
        _, _, lat, prop = self.unroll(vis, prop_emb, act_emb, need_first=False)
        lat, prop = lat[:, keep], prop[:, keep]
        frames = self.decode_in_chunks(lat, decode_chunk)  # B,T,3,H,W
        frames = ((frames.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).permute(0, 1, 3, 4, 2)
        return {
            "frames": frames,
            "latents": lat,
            "proprio": self.denorm_proprio(self.proprio_decoder(prop)),
            "obs_latent": vis[:, -1],
        }


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
