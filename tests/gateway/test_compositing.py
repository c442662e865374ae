import numpy as np

from gateway.compositing import DistractorLayer, composite
from gateway.layers import cut_layers, dilate, inpaint_mask
from shared.contracts import Instance


def _layer(depth_value: float, rows=slice(2, 6), cols=slice(2, 6), colour=(255, 0, 0), layer_id=1) -> DistractorLayer:
    mask = np.zeros((8, 8), bool)
    mask[rows, cols] = True
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[mask] = colour
    return DistractorLayer(id=layer_id, label="object", rgb=rgb, mask=mask, depth=np.where(mask, depth_value, 0).astype(np.float32))


def _frames_with_gripper(gripper_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """K=1,T=2: table (depth 1) everywhere; at t=1 a gripper (green) over the layer's pixels."""
    frames = np.full((1, 2, 8, 8, 3), 100, np.uint8)
    depth = np.ones((1, 2, 8, 8), np.float32)
    frames[0, 1, 3:5, 3:5] = (0, 255, 0)
    depth[0, 1, 3:5, 3:5] = gripper_depth
    return frames, depth


def test_distractor_drawn_over_the_table():
    frames, depth = _frames_with_gripper(0.3)
    out = composite(frames, depth, [_layer(0.8)])
    assert out.shape == frames.shape and out.dtype == np.uint8
    assert (out[0, 0, 2:6, 2:6] == (255, 0, 0)).all()
    assert (out[0, 0, 0, 0] == 100).all()
    assert (frames[0, 0, 2:6, 2:6] == 100).all(), "the input is not modified"


def test_gripper_in_front_stays_visible():
    frames, depth = _frames_with_gripper(0.3)   # nearer than the box (0.8)
    out = composite(frames, depth, [_layer(0.8)])
    assert (out[0, 1, 3:5, 3:5] == (0, 255, 0)).all()
    assert (out[0, 1, 2, 2] == (255, 0, 0)).all()


def test_gripper_behind_is_hidden():
    frames, depth = _frames_with_gripper(0.9)   # farther than the box
    out = composite(frames, depth, [_layer(0.8)])
    assert (out[0, 1, 3:5, 3:5] == (255, 0, 0)).all()


def test_overlapping_layers_use_a_zbuffer():
    frames, depth = _frames_with_gripper(0.3)
    near = _layer(0.5, rows=slice(4, 8), cols=slice(4, 8), colour=(0, 0, 255), layer_id=2)
    out = composite(frames, depth, [near, _layer(0.8)])
    assert (out[0, 0, 5, 5] == (0, 0, 255)).all()      # near layer wins the overlap
    assert (out[0, 0, 2, 2] == (255, 0, 0)).all()
    assert (out[0, 1, 4, 4] == (0, 255, 0)).all()      # the gripper (0.3) beats both


def test_no_layers_is_a_copy():
    frames, depth = _frames_with_gripper(0.3)
    out = composite(frames, depth, [])
    assert out is not frames and np.array_equal(out, frames)


def test_dilate_grows_by_radius():
    mask = np.zeros((9, 9), bool)
    mask[4, 4] = True
    grown = dilate(mask, 2)
    assert grown[4, 2] and grown[2, 4] and grown[5, 5] and not grown[2, 2] and not grown[4, 1]
    edge = np.zeros((5, 5), bool)
    edge[0, 0] = True
    assert dilate(edge, 1).sum() == 3


def test_inpaint_mask_and_layers_from_segments():
    id_map = np.zeros((8, 8), np.int32)
    id_map[1:3, 1:3] = 1
    id_map[5:7, 5:7] = 2
    mask = inpaint_mask(id_map, [1], radius=1)
    assert mask.dtype == np.uint8 and mask[0, 1] == 1 and mask[6, 6] == 0
    obs = np.arange(8 * 8 * 3, dtype=np.uint8).reshape(8, 8, 3)
    depth = np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8)
    inst = [Instance(id=2, label="support", name="board", score=1, bbox=[5, 5, 7, 7], area=4)]
    (layer,) = cut_layers(obs, id_map, depth, inst, [2])
    assert layer.label == "support" and layer.mask.sum() == 4
    assert layer.depth[5, 5] == depth[5, 5] and layer.depth[0, 0] == 0
