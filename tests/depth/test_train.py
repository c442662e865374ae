"""A few training steps on a tiny generated dataset write a loadable checkpoint; augmentation keeps shapes."""

import json

import numpy as np
import torch

from services.depth.augment import augment, gaussian_blur
from services.depth.data import random_specs, render_dataset
from services.depth.model.checkpoint import META_FILE, load_checkpoint
from services.depth.model.config import DepthNetConfig
from services.depth.train import TrainConfig, depth_loss, train_depth


def test_random_specs_are_valid_and_varied():
    specs = random_specs(np.random.default_rng(0), 12)
    assert len({s.shape for s in specs}) >= 3
    assert all(s.name.startswith("random_") for s in specs)


def test_render_dataset_shapes():
    r = render_dataset(2, 2, seed=1)
    assert r.rgb.shape == (4, 64, 64, 3) and r.rgb.dtype == np.uint8
    assert r.depth.shape == (4, 64, 64) and r.depth.dtype == np.float32 and r.depth.min() > 0
    assert r.instances.shape == (4, 64, 64) and (r.instances == 1).any()  # the robot is in view


def test_augment_keeps_shapes_and_range():
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(6, 3, 64, 64)
    out, logd, w = augment(x, torch.zeros(6, 64, 64), torch.ones(6, 64, 64), gen)
    assert out.shape == x.shape and 0 <= float(out.min()) and float(out.max()) <= 1
    assert logd.shape == (6, 64, 64) and w.shape == (6, 64, 64)
    flat = torch.full((1, 3, 9, 9), 0.3)
    assert torch.allclose(gaussian_blur(flat, 1.0), flat)


def test_loss_is_zero_at_the_truth():
    t = torch.randn(2, 8, 8)
    assert float(depth_loss(t, t, torch.ones(2, 8, 8))) == 0.0


def test_few_step_training_writes_a_checkpoint(tmp_path):
    cfg = TrainConfig(n_scenes=2, poses_per_scene=3, val_scenes=1, batch_size=3, steps=3, threads=1,
                      net=DepthNetConfig(widths=(4, 8, 8)))
    meta = train_depth(tmp_path, cfg, progress=False)
    assert meta["steps"] == 3 and meta["train_images"] == 6
    assert json.loads((tmp_path / META_FILE).read_text())["val"]["mae_m"] > 0
    net = load_checkpoint(tmp_path)
    assert net.predict(torch.zeros(1, 64, 64, 3, dtype=torch.uint8)).shape == (1, 64, 64)
