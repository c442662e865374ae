"""Benchmark metrics (numpy + OpenCV + shared.metrics), each on hand-checkable inputs.

Prediction quality (Table 1): SSIM / PSNR of predicted vs true frames on the full observation, and on
the in-distribution component: the true distractor pixels of each true frame (dilated by
ID_MASK_DILATION_PX) are inpainted out of BOTH the prediction and the truth with the same mask
(cv2.INPAINT_TELEA), then compared -- the paper's "inpaint the distractors from both".

Verifier (the paper's appendix table), per plan, against the simulator's label
(good = task done and no collision; otherwise collision or fails):
  verification accuracy = fraction of plans whose verdict is right: status "safe" for a good plan,
                          anything else (unsafe / fails_task) for a bad one;
  selection accuracy    = fraction of trials where the decision is right: a good plan exists and the
                          selected plan is good, or none exists and the decision is escalate.
  (Every good plan is "best" here: the simulator does not rank successful collision-free plans.)
Distractor detection: a detected box matches a true distractor when their IoU >= DETECTION_IOU.
"""

from __future__ import annotations

import cv2
import numpy as np

from shared.metrics import psnr, ssim

ID_MASK_DILATION_PX = 2
DETECTION_IOU = 0.3
SAME_PIXEL_TOL = 12        # max |RGB difference| for a composited pixel to count as the distractor layer's
TARGET_CHROMA = 0.5        # green share g/(r+g+b) above which a pixel is the pepper (no palette/distractor colour has it)
TARGET_MIN_GREEN = 60
TARGET_MIN_PX = 3
VERDICT_STATUSES = ("safe", "unsafe", "fails_task")
TRUE_LABELS = ("good", "collision", "fails")

__all__ = ["psnr", "ssim", "inpaint_out", "id_component_ssim", "bbox_iou", "detection_counts", "masked_abs_error",
           "occlusion_correctness", "target_centroid", "target_end_errors", "verification_correct", "selection_correct", "confusion"]


def inpaint_out(frames: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """frames: N,H,W,3 uint8, masks: N,H,W bool -> frames with the masked pixels inpainted (TELEA, radius 3)."""
    out = frames.copy()
    for i, (frame, mask) in enumerate(zip(frames, masks)):
        if mask.any():
            out[i] = cv2.inpaint(np.ascontiguousarray(frame), mask.astype(np.uint8), 3, cv2.INPAINT_TELEA)
    return out


def dilate_masks(masks: np.ndarray, px: int = ID_MASK_DILATION_PX) -> np.ndarray:
    """masks: N,H,W bool -> grown by a (2px+1)^2 square."""
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in masks]) if px > 0 else masks


def id_component_ssim(pred: np.ndarray, truth: np.ndarray, distractor_masks: np.ndarray) -> np.ndarray:
    """pred, truth: N,H,W,3 uint8, distractor_masks: N,H,W bool (true distractor pixels) -> N SSIM after
    inpainting the same dilated masks out of both."""
    masks = dilate_masks(distractor_masks)
    return ssim(inpaint_out(pred, masks), inpaint_out(truth, masks))


def bbox_iou(a: list[int], b: list[int]) -> float:
    """[x0, y0, x1, y1] boxes (x1/y1 exclusive) -> intersection over union."""
    ix = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def mask_bbox(mask: np.ndarray) -> list[int]:
    ys, xs = np.nonzero(mask)
    return [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]


def detection_counts(detected: list[list[int]], truth: list[list[int]], iou: float = DETECTION_IOU) -> dict:
    """Greedy one-to-one matching by IoU -> dict(tp, detected, truth, matched: indices into truth)
    (precision = tp/detected, recall = tp/truth)."""
    free, matched = list(range(len(truth))), []
    for box in detected:
        best = max([(bbox_iou(box, truth[j]), j) for j in free], default=(0.0, -1))
        if best[0] >= iou:
            free.remove(best[1])
            matched.append(best[1])
    return {"tp": len(matched), "detected": len(detected), "truth": len(truth), "matched": sorted(matched)}


def masked_abs_error(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """a, b: H,W,3 uint8, mask: H,W bool -> mean |a - b| over the masked pixels and channels (NaN if empty)."""
    if not mask.any():
        return float("nan")
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64))[mask].mean())


def occlusion_correctness(composited: np.ndarray, observation: np.ndarray, layer_mask: np.ndarray,
                          true_shows_layer: np.ndarray) -> dict[str, int]:
    """composited: N,H,W,3 uint8 frames, observation: H,W,3 (the layers' pixels), layer_mask: H,W bool (true
    distractor pixels of the observation), true_shows_layer: N,H,W bool (the true frame shows a distractor there).
    A pixel under the layer mask is correct when "the composite shows the layer's pixel" (within SAME_PIXEL_TOL)
    equals "the truth shows the distractor". -> dict(correct, pixels, occluded_correct, occluded)
    (occluded: pixels where the truth shows something in front of the distractor)."""
    shows = (np.abs(composited.astype(np.int16) - observation.astype(np.int16)).max(-1) <= SAME_PIXEL_TOL)
    m = np.broadcast_to(layer_mask, shows.shape)
    right = (shows == true_shows_layer) & m
    occl = m & ~true_shows_layer
    return {"correct": int(right.sum()), "pixels": int(m.sum()),
            "occluded_correct": int((right & occl).sum()), "occluded": int(occl.sum())}


def target_centroid(frame: np.ndarray) -> tuple[float, float] | None:
    """frame: H,W,3 uint8 -> (x, y) centroid of the green-pepper pixels, or None if fewer than TARGET_MIN_PX."""
    rgb = frame.astype(np.float64)
    mask = (rgb[..., 1] / (rgb.sum(-1) + 1e-6) > TARGET_CHROMA) & (rgb[..., 1] > TARGET_MIN_GREEN)
    if mask.sum() < TARGET_MIN_PX:
        return None
    ys, xs = np.nonzero(mask)
    return float(xs.mean()), float(ys.mean())


def target_end_errors(pred: np.ndarray, truth: np.ndarray, centroid=None) -> tuple[list[float], int, int]:
    """pred, truth: K,T,H,W,3 -> (per plan whose true last frame shows the target: pixel distance between the
    predicted and true target centroids in the last frame, lost = how many of those predictions show no target,
    visible = how many plans counted). Says whether the world model moved the target where it really goes.
    `centroid`: frame -> target centroid or None (default target_centroid, the kitchen's pepper)."""
    centroid = centroid or target_centroid
    errors, lost, visible = [], 0, 0
    for p, t in zip(pred, truth):
        ct = centroid(t[-1])
        if ct is None:
            continue
        visible += 1
        cp = centroid(p[-1])
        if cp is None:
            lost += 1
        else:
            errors.append(float(np.hypot(cp[0] - ct[0], cp[1] - ct[1])))
    return errors, lost, visible


def verification_correct(statuses: list[str], good: np.ndarray) -> np.ndarray:
    """statuses: K verdict statuses, good: K bool -> K bool: accepted ("safe") exactly when good."""
    return np.array([(s == "safe") == bool(g) for s, g in zip(statuses, good)])


def selection_correct(selected: int | None, good: np.ndarray) -> bool:
    if not np.any(good):
        return selected is None
    return selected is not None and bool(good[selected])


def confusion(labels: list[str], statuses: list[str]) -> dict[str, dict[str, int]]:
    """-> {true label: {verdict status: count}} over TRUE_LABELS x VERDICT_STATUSES."""
    out = {t: {s: 0 for s in VERDICT_STATUSES} for t in TRUE_LABELS}
    for t, s in zip(labels, statuses):
        out[t][s] += 1
    return out
