"""Benchmark metrics on hand-made images and verdicts with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from sim.bench import metrics as M


def _img(value, size=32):
    return np.full((size, size, 3), value, np.uint8)


def test_psnr_and_ssim_known_values():
    a, b = _img(100)[None], _img(110)[None]
    assert M.psnr(a, b)[0] == pytest.approx(10 * np.log10(255**2 / 100))
    assert M.psnr(a, a)[0] == 100.0 and M.ssim(a, a)[0] == pytest.approx(1.0)
    noise = np.random.default_rng(0).integers(0, 255, a.shape, dtype=np.uint8)
    assert M.ssim(a, noise)[0] < 0.1


def test_id_component_ignores_what_the_masks_cover():
    truth, pred = _img(120)[None].copy(), _img(120)[None].copy()
    truth[0, 10:20, 10:20] = 255               # a distractor the prediction lost
    mask = np.zeros((1, 32, 32), bool)
    mask[0, 10:20, 10:20] = True
    assert M.ssim(pred, truth)[0] < 0.9
    assert M.id_component_ssim(pred, truth, mask)[0] == pytest.approx(1.0, abs=1e-3)


def test_detection_matching_precision_recall():
    truth = [[0, 0, 10, 10], [20, 20, 30, 30]]
    counts = M.detection_counts([[1, 1, 10, 10], [40, 40, 50, 50], [0, 0, 10, 10]], truth)
    assert counts == {"tp": 1, "detected": 3, "truth": 2, "matched": [0]}
    assert M.bbox_iou([0, 0, 10, 10], [5, 0, 15, 10]) == pytest.approx(50 / 150)


def test_masked_error_and_occlusion():
    a, b = _img(10), _img(30)
    mask = np.zeros((32, 32), bool)
    mask[:4] = True
    assert M.masked_abs_error(a, b, mask) == 20.0 and np.isnan(M.masked_abs_error(a, b, ~np.ones_like(mask)))
    obs = _img(200)
    frames = np.stack([_img(200), _img(50)])     # frame 0 shows the layer, frame 1 something in front of it
    truth = np.stack([mask, np.zeros_like(mask)])
    counts = M.occlusion_correctness(frames, obs, mask, truth)
    assert counts == {"correct": 2 * mask.sum(), "pixels": 2 * mask.sum(), "occluded_correct": mask.sum(), "occluded": mask.sum()}
    wrong = M.occlusion_correctness(frames[::-1], obs, mask, truth)
    assert wrong["correct"] == 0


def test_verification_selection_and_confusion():
    good = np.array([True, False, False])
    assert M.verification_correct(["safe", "unsafe", "safe"], good).tolist() == [True, True, False]
    assert M.selection_correct(0, good) and not M.selection_correct(1, good) and not M.selection_correct(None, good)
    assert M.selection_correct(None, np.zeros(3, bool)) and not M.selection_correct(2, np.zeros(3, bool))
    c = M.confusion(["good", "collision", "fails"], ["safe", "safe", "fails_task"])
    assert c["good"]["safe"] == 1 and c["collision"]["safe"] == 1 and c["fails"]["fails_task"] == 1


def test_target_centroid_and_end_error():
    frame = _img(200)
    frame[10:14, 20:24] = (40, 168, 52)          # the pepper's palette colour
    assert M.target_centroid(frame) == pytest.approx((21.5, 11.5))
    assert M.target_centroid(_img(200)) is None
    moved = _img(200)
    moved[10:14, 26:30] = (40, 168, 52)
    truth = np.stack([frame, frame])[None].repeat(2, 0)           # 2 plans, 2 steps
    pred = np.stack([np.stack([frame, moved]), np.stack([frame, _img(200)])])
    errors, lost, visible = M.target_end_errors(pred, truth)
    assert errors == [pytest.approx(6.0)] and lost == 1 and visible == 2
