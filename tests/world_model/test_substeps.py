import numpy as np
import pytest
import torch

from services.world_model.model.substeps import cap_moves, subdivide
from services.world_model.model.world_model import WorldModel
from shared.constants import IMAGE_SIZE, MAX_STEP_DISTANCE


def test_long_moves_split_into_equal_pieces_and_the_gripper_acts_last():
    start = torch.tensor([[0.0, 0.0, 0.2, 0.0]])
    plan = torch.tensor([[[0.25, 0.0, 0.2, 1.0],     # 25 cm, then close: 3 pieces of 1/3 at max 10 cm
                          [0.25, 0.0, 0.2, 0.0],     # no move, open: one step
                          [0.25, 0.1, 0.2, 0.0]]])   # exactly 10 cm: one step
    sub, keep = subdivide(plan, start, max_m=0.10)
    assert keep == [2, 3, 4] and sub.shape == (1, 5, 4)
    assert torch.allclose(sub[0, :3, 0], torch.tensor([0.25 / 3, 0.5 / 3, 0.25]))
    assert sub[0, :2, 3].tolist() == [0.0, 0.0] and sub[0, 2, 3] == 1.0    # open until the move is done
    assert torch.equal(sub[0, keep], plan[0])                              # the plan's own steps are kept


def test_the_batch_shares_its_longest_move_count():
    start = torch.zeros(2, 4)
    plan = torch.tensor([[[0.05, 0.0, 0.0, 0.0]], [[0.30, 0.0, 0.0, 0.0]]])
    sub, keep = subdivide(plan, start, max_m=0.10)
    assert keep == [2] and sub.shape == (2, 3, 4)
    assert torch.allclose(sub[0, :, 0], torch.tensor([0.05 / 3, 0.1 / 3, 0.05]))


def test_moves_are_capped_as_the_robot_caps_them():
    start = torch.tensor([[-0.5, 0.0, 0.1, 0.0]])
    plan = torch.tensor([[[0.5, 0.0, 0.1, 0.0], [0.5, 0.0, 0.1, 0.0]]])
    capped = cap_moves(plan, start)
    assert torch.allclose(capped[0, :, 0], torch.tensor([-0.5 + MAX_STEP_DISTANCE, -0.5 + 2 * MAX_STEP_DISTANCE]))
    with pytest.raises(ValueError):
        subdivide(plan, start, max_m=0.0)


def test_rollout_returns_the_plans_steps_only(tiny_cfg):
    torch.manual_seed(0)
    m = WorldModel(tiny_cfg).eval()
    with torch.no_grad():  # non-zero residual head so the predictor is not the identity
        torch.nn.init.normal_(m.predictor.out_proj.weight, std=0.1)
    obs = torch.rand(2, 1, 3, IMAGE_SIZE, IMAGE_SIZE) * 2 - 1
    plans = torch.tensor(np.tile([[0.3, 0.0, 0.2, 0.0], [0.3, 0.2, 0.2, 1.0], [0.0, 0.2, 0.3, 1.0]], (2, 1, 1)),
                         dtype=torch.float32)
    proprio = torch.tensor([[0.0, 0.0, 0.2, 0.0]] * 2)
    out = m.rollout(obs, proprio, plans, substep_m=0.05)
    assert out["frames"].shape == (2, 3, IMAGE_SIZE, IMAGE_SIZE, 3) and out["latents"].shape[1] == 3
    # the same rollout as feeding the sub-steps by hand and picking the plan's frames
    sub, keep = subdivide(plans, proprio, 0.05)
    by_hand = m.rollout(obs, proprio, sub)
    assert torch.allclose(out["latents"], by_hand["latents"][:, keep], atol=1e-6)
    assert not torch.allclose(out["latents"], m.rollout(obs, proprio, plans)["latents"], atol=1e-4)
