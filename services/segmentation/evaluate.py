"""Segmentation against the simulator's ground truth: IoU per class, detection and false objects.

    python -m services.segmentation.evaluate [--scenes 50] [--predictions/--no-predictions] [--distractors FILE]

Sets of frames, each the first observation and the frames after steps 4 and 8 of one sampled plan:
clean scenes, scenes with novel distractors (sim/distractors/default.json or --distractors), the same renders blurred
(`degrade`: a stand-in for a world model's soft predictions), and, if the world-model checkpoint
exists, its predicted frames of the same plans (scored against the simulator's frames). Distractor instances are matched to `object` instances by best IoU.
Evaluation only: the service never imports `sim`.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from services.segmentation.backends.opencv import OpenCVSegmentation
from shared.settings import get_settings

FRAME_STEPS = (4, 8)         # plan steps whose frames are scored besides the first observation
DETECTED_IOU = 0.5           # a ground-truth instance counts as found at this IoU
FALSE_OBJECT_IOU = 0.2       # an `object` instance overlapping no real object this much is false
BLUR_SIGMA = 1.0             # px: Gaussian blur of the degraded renders


def degrade(frames: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """frames: F,H,W,3 uint8 -> blurred, slightly desaturated, noisy copies (F,H,W,3 uint8)."""
    import cv2

    soft = np.stack([cv2.GaussianBlur(f, (0, 0), BLUR_SIGMA) for f in frames]).astype(np.float32)
    soft = 0.92 * soft + 0.08 * soft.mean(-1, keepdims=True) + rng.normal(0, 3, soft.shape)
    return np.clip(soft, 0, 255).astype(np.uint8)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def score_frame(pred_map, pred_instances, gt_map, gt_names: dict[int, str], stats: dict) -> None:
    """Add one frame's IoUs to `stats` (class -> list of IoU; 'false_objects' -> counts)."""
    by_name = {inst.name: inst.id for inst in pred_instances if inst.name != "object"}
    objects = [inst.id for inst in pred_instances if inst.name == "object"]
    matched_objects: set[int] = set()
    for gid, name in gt_names.items():
        gt = gt_map == gid
        if gt.sum() < 4:                        # occluded or off-screen
            continue
        if name in by_name:
            stats[name].append(_iou(pred_map == by_name[name], gt))
        elif name in ("robot", "pepper", "pan", "cutting_board", "stove", "spoon"):
            stats[name].append(0.0)
        else:
            ious = [(_iou(pred_map == oid, gt), oid) for oid in objects if oid not in matched_objects]
            best, oid = max(ious, default=(0.0, None))
            stats["distractor"].append(best)
            if oid is not None and best > 0:
                matched_objects.add(oid)
    real = np.isin(gt_map, [g for g, n in gt_names.items()])
    for oid in set(objects) - matched_objects:
        overlap = np.logical_and(pred_map == oid, real).sum() / max(1, (pred_map == oid).sum())
        stats["false_objects"].append(float(overlap < FALSE_OBJECT_IOU))


def _frames(seed: int, distractors, horizon: int = 8):
    """-> sim, plan: T,4, frames: F,H,W,3 uint8, instance maps: F,H,W int32 (first + FRAME_STEPS)."""
    from sim.plans import sample_plans
    from sim.simulator import Simulator

    sim = Simulator.from_seed(seed, distractors)
    first = sim.observe()
    plans, _ = sample_plans(sim.scene.layout, 1, np.random.default_rng(seed), horizon=horizon, start=first.proprio[:3])
    rollout = sim.rollout(plans[0])
    rgb = np.stack([first.rgb] + [rollout.rgb[s - 1] for s in FRAME_STEPS])
    inst = np.stack([first.instances] + [rollout.instances[s - 1] for s in FRAME_STEPS])
    names = {i.id: i.name for i in sim.instance_table}
    return first, plans[0], rgb, inst, names


def _report(title: str, stats: dict) -> None:
    print(f"\n{title}")
    for name in sorted(k for k in stats if k != "false_objects"):
        ious = np.asarray(stats[name])
        print(f"  {name:14s} IoU {ious.mean():.3f}  found@{DETECTED_IOU} {np.mean(ious >= DETECTED_IOU):.2f}  (n={len(ious)})")
    false = stats.get("false_objects", [])
    print(f"  false objects: {int(np.sum(false))} of {len(false)} unmatched object instances")


def _load_world_model():
    checkpoint = get_settings().world_model_checkpoint
    if not (checkpoint / "config.json").exists():
        return None
    from services.world_model.backends.embedded import EmbeddedWorldModel

    return EmbeddedWorldModel(checkpoint)


def main(
    scenes: int = typer.Option(50, help="scenes per set"),
    predictions: bool = typer.Option(True, help="also score world-model predictions (needs the checkpoint)"),
    distractors: Optional[Path] = typer.Option(None, help="novel distractor file (default: sim/distractors/default.json)"),
) -> None:
    from sim.distractor_spec import DEFAULT_FILE, load_distractors

    seg = OpenCVSegmentation()
    world_model = _load_world_model() if predictions else None
    specs = load_distractors(distractors or DEFAULT_FILE)
    rng = np.random.default_rng(0)
    sets: dict[str, dict] = defaultdict(lambda: defaultdict(list))

    def score(title: str, rgb: np.ndarray, inst: np.ndarray, names: dict) -> None:
        pred_maps, pred_instances = seg.segment(rgb)
        for f in range(len(rgb)):
            score_frame(pred_maps[f], pred_instances[f], inst[f], names, sets[title])

    for seed in range(scenes):
        for kind, distractors in (("clean", None), ("novel distractors", specs)):
            first, plan, rgb, inst, names = _frames(seed, distractors)
            score(f"renders, {kind}", rgb, inst, names)
            score(f"blurred renders (sigma {BLUR_SIGMA:g} px), {kind}", degrade(rgb, rng), inst, names)
            if world_model is not None:
                out = world_model.rollout(first.rgb[None], plan[None], first.proprio)
                predicted = out["frames"][0][[s - 1 for s in FRAME_STEPS]]
                score(f"world-model predictions, {kind}", predicted, inst[1:], names)
    for title, stats in sets.items():
        frames_per_scene = len(FRAME_STEPS) if title.startswith("world") else 1 + len(FRAME_STEPS)
        _report(f"{title}: {scenes} scenes x {frames_per_scene} frames", stats)
    if predictions and world_model is None:
        print("\n(no world-model checkpoint: predictions not scored)")


if __name__ == "__main__":
    typer.run(main)
