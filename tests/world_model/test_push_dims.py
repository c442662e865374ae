"""A planar embodiment's world model (2-d actions and proprio, no gripper, 96 px frames): the config, the
rollout with and without sub-steps, and the training sampler's grasp events (none without a gripper)."""

import numpy as np
import pytest
import torch

from services.world_model.model.config import NormStats, WorldModelConfig
from services.world_model.model.runtime import WorldModelRuntime
from services.world_model.model.substeps import subdivide
from services.world_model.model.world_model import WorldModel
from services.world_model.train_data import gripper_events


def planar_config(**over) -> WorldModelConfig:
    fields = dict(image_size=96, grid=12, action_dim=2, proprio_dim=2, position_dims=2, gripper_index=None,
                  max_step_m=0.1, latent_dim=8, encoder_channels=(8, 8), decoder_channels=(8, 8, 8), pred_width=16,
                  pred_depth=1, pred_heads=2, norm=NormStats.identity(2, 2))
    return WorldModelConfig(**{**fields, **over})


def test_planar_rollout_shapes_with_and_without_substeps():
    torch.manual_seed(0)
    runtime = WorldModelRuntime(WorldModel(planar_config()))
    obs = np.random.default_rng(0).integers(0, 255, (1, 96, 96, 3), dtype=np.uint8)
    plans = np.array([[[0.0, 0.0], [0.25, 0.0], [0.25, 0.1]]], np.float32)
    for substep in (None, 0.05):
        out = runtime.rollout_numpy(obs, plans, np.array([0.0, 0.0], np.float32), substep_m=substep)
        assert out["frames"].shape == (1, 3, 96, 96, 3)
        assert out["proprio"].shape == (1, 3, 2)
    assert runtime.rollout_numpy(obs, plans)["frames"].shape == (1, 3, 96, 96, 3)   # proprio estimated


def test_planar_substeps_cap_and_split_along_two_axes():
    plan = torch.tensor([[[0.3, 0.0]]])
    sub, keep = subdivide(plan, torch.zeros(1, 2), max_m=0.05, dims=2, gripper=None, max_step=0.1)
    assert keep == [1] and torch.allclose(sub[0, -1], torch.tensor([0.1, 0.0]))   # capped at 0.1 m, two halves
    assert torch.allclose(sub[0, 0], torch.tensor([0.05, 0.0]))


def test_config_refuses_a_gripper_inside_the_position_or_outside_the_vector():
    with pytest.raises(ValueError, match="gripper_index"):
        planar_config(gripper_index=2)
    with pytest.raises(ValueError, match="position_dims"):
        planar_config(position_dims=3)
    assert WorldModelConfig().gripper_index == 3 and WorldModelConfig().position_dims == 3   # the kitchen's


def test_no_grasp_events_without_a_gripper():
    assert not gripper_events(np.ones((2, 3, 2), np.float32), np.ones((2, 4, 2), np.float32)).any()


TOP_DOWN = [[160.0, 0.0, 0.0, 48.0], [0.0, -160.0, 0.0, 48.0], [0.0, 0.0, 0.0, 1.0]]


def test_planar_spatial_features_project_points_on_the_table():
    from services.world_model.model.spatial import SpatialActionFeatures

    cfg = planar_config(camera_projection=TOP_DOWN, robot_base=[0.0, 0.0, 0.0], spatial_features=3)
    spatial = SpatialActionFeatures(cfg)
    uv = spatial.project(torch.tensor([[0.1, 0.1]]))
    assert torch.allclose(uv, torch.tensor([[64.0, 32.0]]))
    feats = spatial(torch.tensor([[[0.1, 0.1]]]), torch.tensor([[[0.0, 0.0]]]))
    assert feats.shape == (1, 1, 144, 3)
    hottest = int(feats[0, 0, :, 0].argmax())        # the patch whose centre is nearest (64, 32): row 3, col 7
    assert divmod(hottest, 12) == (3, 7)
    torch.manual_seed(0)
    runtime = WorldModelRuntime(WorldModel(cfg))
    obs = np.zeros((1, 96, 96, 3), np.uint8)
    out = runtime.rollout_numpy(obs, np.zeros((2, 3, 2), np.float32), np.zeros(2, np.float32), substep_m=0.05)
    assert out["frames"].shape == (2, 3, 96, 96, 3)


def test_a_novelty_bank_from_another_embodiments_clean_frames():
    from services.world_model.novelty_build import BankConfig, build_bank

    class Patches:
        name, model = "stub", "stub"

        def encode_patches(self, frames):
            return frames[:, ::48, ::48].astype(np.float32)          # F,2,2,3 "patches"

    asked = []

    def frames(seed, scenes, stride):
        asked.append(seed)
        return np.random.default_rng(seed).integers(0, 255, (scenes, 96, 96, 3), dtype=np.uint8)

    bank = build_bank(Patches(), BankConfig(scenes=3, seed=0, calib_scenes=2, calib_seed=100, size=5),
                      log=lambda *_: None, frames=frames)
    assert asked == [0, 100] and bank.grid == (2, 2) and len(bank.bank) == 5
