"""Fixtures: a tiny model config and a tiny synthetic dataset in the simulator's contract format."""

from __future__ import annotations

import pytest

from tests.world_model.synthetic import write_dataset

TINY_MODEL = {
    "latent_dim": 8, "encoder_channels": [8, 8], "decoder_channels": [16, 8, 8], "decoder_res_up": False,
    "action_emb_dim": 4, "proprio_emb_dim": 4, "pred_width": 16, "pred_depth": 1, "pred_heads": 2,
}


@pytest.fixture
def tiny_cfg():
    from services.world_model.model.config import WorldModelConfig

    return WorldModelConfig.from_dict(dict(TINY_MODEL))


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("wm_data")
    return write_dataset(root / "train", n=8, horizon=8, seed=0), write_dataset(root / "val", n=4, horizon=8, seed=1)
