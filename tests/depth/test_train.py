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


def test_fine_tune_continues_from_a_checkpoint(tmp_path):
    base, tuned = tmp_path / "base", tmp_path / "tuned"
    small = DepthNetConfig(widths=(4, 8, 8))
    train_depth(base, TrainConfig(n_scenes=2, poses_per_scene=3, val_scenes=1, batch_size=3, steps=2, net=small),
                progress=False)
    # the fine-tune keeps the checkpoint's network (not TrainConfig's default widths) and its prior
    meta = train_depth(tuned, TrainConfig(n_scenes=2, poses_per_scene=3, val_scenes=1, batch_size=3, steps=2, seed=5,
                                          robot_weight=8.0, near_fraction=1.0, init_from=base), progress=False)
    assert meta["config"]["init_from"] == str(base) and meta["config"]["robot_weight"] == 8.0
    assert meta["val"]["robot_mae_m"] > 0
    assert meta["init_from_meta"]["steps"] == 2 and meta["init_from_meta"]["config"]["seed"] == 0
    before, after = load_checkpoint(base), load_checkpoint(tuned)
    assert after.cfg.widths == (4, 8, 8)
    assert torch.equal(before.prior_log, after.prior_log)
    changed = [k for k, v in before.state_dict().items() if not torch.equal(v, after.state_dict()[k])]
    assert changed  # the optimiser moved the weights it started from
    # with a zero learning rate the fine-tune writes back exactly the weights it loaded
    still = tmp_path / "still"
    train_depth(still, TrainConfig(n_scenes=1, poses_per_scene=2, val_scenes=1, batch_size=2, steps=1, lr=0.0,
                                   weight_decay=0.0, init_from=base), progress=False)
    same = load_checkpoint(still).state_dict()
    assert all(torch.equal(v, same[k]) for k, v in before.state_dict().items())


def test_robot_pixels_get_their_own_loss_weight():
    from services.depth.data import Renders
    from services.depth.train import _tensors

    inst = np.array([[[0, 1, 7]]], np.int32)
    r = Renders(np.zeros((1, 1, 3, 3), np.uint8), np.ones((1, 1, 3), np.float32), inst)
    _, _, w = _tensors(r, torch.zeros(1, 3), robot_weight=9.0)
    assert w.tolist() == [[[1.0, 9.0, 4.0]]]
