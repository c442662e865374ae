"""Inpainting against the simulator's ground truth: how close is a scene with its novel distractors
inpainted out to the same scene rendered without them?

    python -m services.inpainting.evaluate [--scenes 50]

Masks come from the segmentation service's OpenCV backend (`object` instances: what ReOI would
inpaint) and, for reference, from the simulator's distractor ids. Reported: mean absolute error
(0-255) and PSNR over the true distractor footprints grown by `RIM_PX` (their anti-aliased rims
differ from the clean render too), per mask dilation. Evaluation only: the
service never imports `sim`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import typer

from services.inpainting.backends.opencv import DILATE_PX, OpenCVInpainting

DILATIONS = (0, 1, 2, 3)
RIM_PX = 2


def _scene_pair(seed: int, specs):
    """-> (with: H,W,3, without: H,W,3 uint8 renders, distractor footprint: H,W bool) or None."""
    from sim.simulator import Simulator

    sim = Simulator.from_seed(seed, specs)
    if not sim.scene.distractors:
        return None
    observation = sim.observe()
    clean = Simulator(dataclasses.replace(sim.scene, distractors=[])).observe()
    known = {"robot", "pepper", "pan", "cutting_board", "stove", "spoon"}
    footprint = np.isin(observation.instances, [i.id for i in sim.instance_table if i.name not in known])
    return observation.rgb, clean.rgb, footprint


def main(scenes: int = typer.Option(50, help="scenes with distractors to try")) -> None:
    from services.segmentation.backends.opencv import OpenCVSegmentation
    from sim.distractor_spec import DEFAULT_FILE, load_distractors

    specs = load_distractors(DEFAULT_FILE)
    pairs = [p for p in (_scene_pair(seed, specs) for seed in range(scenes)) if p is not None]
    images = np.stack([p[0] for p in pairs])
    clean = np.stack([p[1] for p in pairs]).astype(np.float32)
    import cv2

    footprints = np.stack([p[2] for p in pairs])
    kernel = np.ones((2 * RIM_PX + 1, 2 * RIM_PX + 1), np.uint8)
    region = np.stack([cv2.dilate(f.astype(np.uint8), kernel).astype(bool) for f in footprints])
    id_maps, instances = OpenCVSegmentation().segment(images)
    segmented = np.stack([np.isin(m, [i.id for i in inst if i.name == "object"]) for m, inst in zip(id_maps, instances)])
    print(f"{len(pairs)} scenes with novel distractors; error over the distractor footprints + {RIM_PX} px")
    print(f"  no inpainting:  MAE {np.abs(images - clean)[region].mean():5.1f}")
    for source, masks in (("segmented", segmented), ("ground-truth", footprints)):
        for dilate in DILATIONS:
            out = OpenCVInpainting(dilate_px=dilate).inpaint(images, masks.astype(np.uint8)).astype(np.float32)
            err = (out - clean)[region]
            psnr = 10 * np.log10(255.0**2 / max(float((err**2).mean()), 1e-6))
            mark = "  (default)" if dilate == DILATE_PX else ""
            print(f"  {source:12s} masks, dilate {dilate} px: MAE {np.abs(err).mean():5.1f}  PSNR {psnr:5.1f} dB{mark}")


if __name__ == "__main__":
    typer.run(main)
