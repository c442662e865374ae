"""Spatial action features: the calibrated projection matches the simulator's camera; the heat peaks where the waypoint lands."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from services.world_model.model.config import WorldModelConfig  # noqa: E402
from services.world_model.model.spatial import SpatialActionFeatures  # noqa: E402
from sim.calibration import sim_camera_projection  # noqa: E402
from services.world_model.model.world_model import WorldModel  # noqa: E402
from sim.camera import Camera  # noqa: E402


def spatial_config() -> WorldModelConfig:
    projection, base = sim_camera_projection(64)
    return WorldModelConfig(camera_projection=projection, robot_base=base)


def test_projection_matches_the_simulator_camera():
    features = SpatialActionFeatures(spatial_config())
    points = np.random.default_rng(0).uniform([-0.5, -0.35, 0.0], [0.5, 0.35, 0.45], (32, 3))
    ours = features.project(torch.tensor(points, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(ours, Camera().project(points), atol=1e-3)


def test_point_heat_peaks_at_the_patch_under_the_waypoint():
    cfg = spatial_config()
    features = SpatialActionFeatures(cfg)
    action = torch.tensor([[[0.3, -0.2, 0.05, 0.0]]])
    u, v = Camera().project(np.array([[0.3, -0.2, 0.05]]))[0]
    cell = cfg.image_size / cfg.grid
    expected = int(v // cell) * cfg.grid + int(u // cell)
    heat = features(action)  # 1,1,P,2
    assert heat.shape == (1, 1, cfg.num_patches, 2)
    assert int(heat[0, 0, :, 0].argmax()) == expected
    assert float(heat[..., 1].max()) == pytest.approx(1.0, abs=0.05)  # the arm segment passes through patches


def test_the_model_takes_spatial_tokens_and_the_config_validates():
    cfg = spatial_config()
    assert cfg.token_dim == cfg.latent_dim + cfg.proprio_emb_dim + cfg.action_emb_dim + 2
    model = WorldModel(cfg)
    out = model.rollout(torch.zeros(2, 1, 3, 64, 64), None, torch.full((2, 4, 4), 0.1))
    assert out["frames"].shape == (2, 4, 64, 64, 3)
    with pytest.raises(ValueError, match="3x4"):
        WorldModelConfig(camera_projection=[[1.0, 0.0]], robot_base=[0.0, 0.0, 0.0])
