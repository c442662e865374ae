import numpy as np
import pytest
import torch

from services.world_model.model.config import WorldModelConfig
from services.world_model.model.predictor import frame_causal_attention, frame_causal_mask
from services.world_model.model.world_model import WorldModel
from shared.constants import IMAGE_SIZE


def _model(cfg, seed=0):
    torch.manual_seed(seed)
    m = WorldModel(cfg).eval()
    with torch.no_grad():  # non-zero residual head so the predictor is not the identity
        torch.nn.init.normal_(m.predictor.out_proj.weight, std=0.1)
    return m


def test_frame_causal_mask():
    m = frame_causal_mask(3, 2)
    frame = np.repeat(np.arange(3), 2)
    assert m.shape == (6, 6)
    for i in range(6):
        for j in range(6):
            assert bool(m[i, j]) == (frame[j] <= frame[i])


def test_block_attention_equals_masked_attention():
    q, k, v = (torch.randn(2, 3, 12, 5) for _ in range(3))  # 3 frames of 4 patches
    masked = torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=frame_causal_mask(3, 4))
    assert torch.allclose(frame_causal_attention(q, k, v, patches=4), masked, atol=1e-6)
    assert torch.allclose(frame_causal_attention(q[:, :, 8:], k, v, patches=4, first_frame=2), masked[:, :, 8:], atol=1e-6)


def test_predictor_is_frame_causal(tiny_cfg):
    m = _model(tiny_cfg)
    b, n, p = 2, tiny_cfg.num_hist, tiny_cfg.num_patches
    vis = torch.randn(b, n, p, tiny_cfg.latent_dim)
    pe, ae = torch.randn(b, n, tiny_cfg.proprio_emb_dim), torch.randn(b, n, tiny_cfg.action_emb_dim)
    v1, p1 = m.predict(vis, pe, ae)
    vis2 = vis.clone()
    vis2[:, -1] += 1.0  # change only the last frame
    v2, p2 = m.predict(vis2, pe, ae)
    assert torch.allclose(v1[:, :-1], v2[:, :-1], atol=1e-6) and torch.allclose(p1[:, :-1], p2[:, :-1], atol=1e-6)
    assert not torch.allclose(v1[:, -1], v2[:, -1])


def test_shapes(tiny_cfg):
    m = _model(tiny_cfg)
    obs = torch.rand(2, 3, 3, IMAGE_SIZE, IMAGE_SIZE) * 2 - 1
    z = m.encode(obs)
    assert z.shape == (2, 3, tiny_cfg.num_patches, tiny_cfg.latent_dim)
    assert m.decode(z).shape == obs.shape
    v, p = m.predict(z, torch.zeros(2, 3, tiny_cfg.proprio_emb_dim), torch.zeros(2, 3, tiny_cfg.action_emb_dim))
    assert v.shape == z.shape and p.shape == (2, 3, tiny_cfg.proprio_emb_dim)
    for ht in (1, 2, 3):
        out = m.rollout(obs[:, :ht], torch.zeros(2, 4) if ht % 2 else None, torch.rand(2, 5, 4))
        assert out["frames"].shape == (2, 5, IMAGE_SIZE, IMAGE_SIZE, 3) and out["frames"].dtype == torch.uint8
        assert out["latents"].shape == (2, 5, tiny_cfg.num_patches, tiny_cfg.latent_dim)
        assert out["proprio"].shape == (2, 5, 4) and out["obs_latent"].shape == (2, tiny_cfg.num_patches, tiny_cfg.latent_dim)
    with pytest.raises(ValueError):
        m.rollout(obs.repeat(1, 2, 1, 1, 1)[:, :4], None, torch.rand(2, 5, 4))


def test_single_frame_history_equals_repeated_history(tiny_cfg):
    m = _model(tiny_cfg)
    obs = torch.rand(1, 1, 3, IMAGE_SIZE, IMAGE_SIZE) * 2 - 1
    acts = torch.rand(1, 4, 4)
    one = m.rollout(obs, None, acts)  # proprio estimated from the frame; padded history "holds"
    rep = m.rollout(obs.repeat(1, 3, 1, 1, 1), None, acts)
    assert torch.allclose(one["latents"], rep["latents"], atol=1e-6)


def test_batched_rollout_equals_per_plan(tiny_cfg):
    m = _model(tiny_cfg)
    obs = torch.rand(1, 2, 3, IMAGE_SIZE, IMAGE_SIZE) * 2 - 1
    plans = torch.rand(4, 6, 4)
    batched = m.rollout(obs.expand(4, -1, -1, -1, -1), torch.zeros(4, 4), plans)
    for i in range(4):
        single = m.rollout(obs, torch.zeros(1, 4), plans[i : i + 1])
        assert torch.allclose(batched["latents"][i], single["latents"][0], atol=1e-5)
        assert (batched["frames"][i].int() - single["frames"][0].int()).abs().max() <= 1


def test_config_validation():
    with pytest.raises(ValueError):
        WorldModelConfig(grid=7)
    with pytest.raises(ValueError):
        WorldModelConfig(num_pred=2)
    with pytest.raises(ValueError):
        WorldModelConfig(pred_width=100, pred_heads=3)
    with pytest.raises(ValueError):
        WorldModelConfig.from_dict({"nonsense": 1})
    cfg = WorldModelConfig()
    assert WorldModelConfig.from_dict(cfg.to_dict()) == cfg


def test_last_only_prediction_equals_the_last_row_of_the_full_pass(tiny_cfg):
    m = _model(tiny_cfg)
    tokens = torch.randn(2, tiny_cfg.num_hist, tiny_cfg.num_patches, tiny_cfg.token_dim)
    with torch.no_grad():
        full, last = m.predictor(tokens), m.predictor(tokens, last_only=True)
    assert last.shape == (2, 1, *full.shape[2:])
    assert torch.allclose(last[:, 0], full[:, -1], atol=1e-5)
    obs = torch.rand(2, 1, 3, IMAGE_SIZE, IMAGE_SIZE) * 2 - 1
    z, pe = m.encode(obs).expand(-1, tiny_cfg.num_hist, -1, -1), torch.randn(2, tiny_cfg.num_hist, tiny_cfg.proprio_emb_dim)
    ae = m.embed_actions(torch.rand(2, tiny_cfg.num_hist + 3, 4))
    with torch.no_grad():
        _, _, v_full, p_full = m.unroll(z, pe, ae)
        _, _, v_fast, p_fast = m.unroll(z, pe, ae, need_first=False)
    assert torch.allclose(v_full, v_fast, atol=1e-5) and torch.allclose(p_full, p_fast, atol=1e-5)
