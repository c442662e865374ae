"""The U-Net's shapes and range, and the safetensors checkpoint round trip."""

import json

import pytest
import torch

from services.depth.model.checkpoint import CONFIG_FILE, WEIGHTS_FILE, load_checkpoint, save_checkpoint
from services.depth.model.config import DepthNetConfig
from services.depth.model.network import DepthUNet, count_parameters

SMALL = DepthNetConfig(widths=(4, 8, 8))


def test_predict_shapes_and_range():
    net = DepthUNet(SMALL).eval()
    rgb = torch.randint(0, 256, (3, 64, 64, 3), dtype=torch.uint8)
    depth = net.predict(rgb)
    assert depth.shape == (3, 64, 64) and depth.dtype == torch.float32
    assert float(depth.min()) >= SMALL.depth_min and float(depth.max()) <= SMALL.depth_max


def test_default_config_size_is_compact():
    assert 100_000 <= count_parameters(DepthUNet(DepthNetConfig())) <= 500_000


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        DepthNetConfig(widths=(8,))
    with pytest.raises(ValueError):
        DepthNetConfig(depth_min=2.0, depth_max=1.0)
    with pytest.raises(ValueError):
        DepthNetConfig.from_dict({"nope": 1})


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    net = DepthUNet(SMALL)
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.1)
    net.set_prior(torch.rand(64, 64) + 0.5)
    save_checkpoint(net, tmp_path, dtype=torch.float32, meta={"steps": 0})
    assert json.loads((tmp_path / CONFIG_FILE).read_text())["widths"] == [4, 8, 8]
    loaded = load_checkpoint(tmp_path)
    rgb = torch.randint(0, 256, (2, 64, 64, 3), dtype=torch.uint8)
    assert torch.allclose(net.eval().predict(rgb), loaded.predict(rgb))
    assert torch.equal(loaded.prior_log, net.prior_log)
    with open(tmp_path / WEIGHTS_FILE, "rb") as f:
        assert f.read(1) != b"\x80"  # a safetensors header, never a pickle


def test_missing_checkpoint_names_the_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match="reoi train depth"):
        load_checkpoint(tmp_path)
