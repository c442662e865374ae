"""A stand-in dino_wm checkout for the DINO-WM backend tests: tiny modules with dino_wm's names.

`write_standin_source(root)` writes `models/` with `visual_world_model.VWorldModel` (the constructor,
encode / predict / rollout / separate_emb / decode / decode_obs of dino_wm, with its shapes) and
`standin.py` (tiny encoder, predictor, decoder, proprio/action embeddings). The model records the
last rollout's inputs so tests can check our conventions; the decoder outputs zeros ([-1,1] scale).
"""

from __future__ import annotations

from pathlib import Path

STANDIN = '''
import torch
from torch import nn


class Embedding(nn.Module):
    """dino_wm's ProprioceptiveEmbedding: x: B,T,in_chans -> B,T,emb_dim."""

    def __init__(self, in_chans, emb_dim):
        super().__init__()
        self.in_chans, self.emb_dim = in_chans, emb_dim
        self.proj = nn.Linear(in_chans, emb_dim)

    def forward(self, x):
        return self.proj(x)


class Encoder(nn.Module):
    """x: N,3,S,S -> N,4,emb_dim (a 2x2 patch grid)."""

    name = "dinov2_standin"
    patch_size = 14
    latent_ndim = 2

    def __init__(self, emb_dim=8):
        super().__init__()
        self.emb_dim = emb_dim
        self.proj = nn.Linear(3, emb_dim)

    def forward(self, x):
        pooled = nn.functional.adaptive_avg_pool2d(x, 2).flatten(2).transpose(1, 2)
        return self.proj(pooled)


class Predictor(nn.Module):
    """z: B,(T*P),D -> same, a residual linear map with a plain tensor attribute (like dino_wm's mask)."""

    def __init__(self, dim):
        super().__init__()
        self.lin = nn.Linear(dim, dim)
        self.bias_mask = torch.ones(4)

    def forward(self, x):
        return x + 0.01 * self.lin(x)


class Decoder(nn.Module):
    """z: B,T,P,D -> (B*T,3,S,S zeros, diff)."""

    def __init__(self, size):
        super().__init__()
        self.size = size
        self.scale = nn.Parameter(torch.zeros(()))

    def forward(self, z):
        b, t = z.shape[:2]
        return self.scale * torch.ones(b * t, 3, self.size, self.size), torch.zeros(1)
'''

VWM = '''
import torch
from torch import nn


class VWorldModel(nn.Module):
    def __init__(self, image_size, num_hist, num_pred, encoder, proprio_encoder, action_encoder, decoder,
                 predictor, proprio_dim=0, action_dim=0, concat_dim=0, num_action_repeat=7,
                 num_proprio_repeat=7, train_encoder=True, train_predictor=False, train_decoder=True):
        super().__init__()
        assert concat_dim == 1
        self.image_size, self.num_hist, self.num_pred = image_size, num_hist, num_pred
        self.encoder, self.proprio_encoder, self.action_encoder = encoder, proprio_encoder, action_encoder
        self.decoder, self.predictor = decoder, predictor
        self.proprio_dim, self.action_dim = proprio_dim * num_proprio_repeat, action_dim * num_action_repeat
        self.calls = []

    def eval(self):
        super().eval()  # like dino_wm's: returns None, not the module

    def encode(self, obs, act):
        """obs: visual b,t,3,S,S, proprio b,t,Dp; act: b,t,Da -> z: b,t,P,D+Ep+Ea."""
        b, t = obs["visual"].shape[:2]
        vis = self.encoder(obs["visual"].reshape(b * t, *obs["visual"].shape[2:]))
        vis = vis.reshape(b, t, *vis.shape[1:])
        p = self.proprio_encoder(obs["proprio"])[:, :, None].expand(-1, -1, vis.shape[2], -1)
        a = self.action_encoder(act)[:, :, None].expand(-1, -1, vis.shape[2], -1)
        return torch.cat([vis, p, a], dim=3)

    def predict(self, z):
        b, t, p, d = z.shape
        return self.predictor(z.reshape(b, t * p, d)).reshape(b, t, p, d)

    def replace_actions_from_z(self, z, act):
        z = z.clone()
        z[..., -self.action_dim:] = self.action_encoder(act)[:, :, None].expand(-1, -1, z.shape[2], -1)
        return z

    def separate_emb(self, z):
        cut = self.proprio_dim + self.action_dim
        visual, proprio = z[..., :-cut], z[:, :, 0, -cut:-self.action_dim]
        return {"visual": visual, "proprio": proprio}, z[:, :, 0, -self.action_dim:]

    def rollout(self, obs_0, act):
        """obs_0: visual b,n,3,S,S; act: b,t+n,Da -> (z_obses, z) over n+t+1 frames."""
        self.calls.append({"obs_0": {k: v.clone() for k, v in obs_0.items()}, "act": act.clone()})
        n = obs_0["visual"].shape[1]
        z = self.encode(obs_0, act[:, :n])
        action = act[:, n:]
        for t in range(action.shape[1]):
            z_new = self.replace_actions_from_z(self.predict(z[:, -self.num_hist:])[:, -1:], action[:, t:t + 1])
            z = torch.cat([z, z_new], dim=1)
        z = torch.cat([z, self.predict(z[:, -self.num_hist:])[:, -1:]], dim=1)
        z_obses, _ = self.separate_emb(z)
        return z_obses, z

    def decode_obs(self, z_obs):
        b, t = z_obs["visual"].shape[:2]
        visual, diff = self.decoder(z_obs["visual"])
        return {"visual": visual.reshape(b, t, *visual.shape[1:]), "proprio": z_obs["proprio"]}, diff

    def decode(self, z):
        z_obs, _ = self.separate_emb(z)
        return self.decode_obs(z_obs)
'''


def write_standin_source(root: Path) -> Path:
    (root / "models").mkdir(parents=True, exist_ok=True)
    (root / "models" / "__init__.py").write_text("")
    (root / "models" / "standin.py").write_text(STANDIN)
    (root / "models" / "visual_world_model.py").write_text(VWM)
    return root
