"""Depth error on held-out simulator renders: `python -m services.depth.evaluate [--checkpoint DIR]`.

Scenes hold the shipped distractor files (sim/distractors/default.json, alt.json), which training
never sees. Per scene the simulator renders
  A: the observation (gripper at its start pose, distractors present),
  B: the gripper posed next to a distractor (distractors present)       -> per-class MAE / AbsRel,
  C: the same pose in the same scene without distractors (what the world model predicts after
     inpainting)                                                         -> compositing order.
Compositing (gateway.compositing) shows a distractor pixel of A in frame C where
depth_A < depth_C. Order accuracy is the share of pixels under a distractor of A where the
estimated depths make the same choice as the ground truth, split by what C shows there: the
robot (gripper/arm in front of or behind the object) or the background. "blurred" runs C (and B)
through a Gaussian blur (sigma BLUR_SIGMA px), a stand-in for the world model's soft predictions.

    rgb: N,H,W,3 uint8   depth: N,H,W float32 metres   instances: N,H,W int32
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import cv2
import numpy as np

from sim.camera import Camera
from sim.distractor_spec import ALT_FILE, DEFAULT_FILE, load_distractors
from sim.sampling import sample_scene
from sim.scene import FIRST_DISTRACTOR_ID, PAN_ID, PEPPER_ID, ROBOT_ID, SPOON_ID, BOARD_ID, STOVE_ID
from sim.simulator import Simulator
from shared.constants import TABLE_SIZE

from services.depth.data import near_pose, pose_robot

EVAL_SEED = 900_000          # far from every training seed
BLUR_SIGMA = 1.0
TABLE_TOLERANCE_M = 0.01     # a background pixel whose 3D point is this close to z = 0 is table
ORDER_MARGIN_M = 0.02        # the "clear" order accuracy skips pairs closer than this in true depth
CLASS_IDS = {"robot": (ROBOT_ID,), "pepper": (PEPPER_ID,), "pan": (PAN_ID,), "board+stove": (BOARD_ID, STOVE_ID),
             "spoon": (SPOON_ID,)}


@dataclass
class Frames:
    rgb: list
    depth: list
    instances: list

    @classmethod
    def empty(cls) -> "Frames":
        return cls([], [], [])

    def add(self, obs) -> None:
        self.rgb.append(obs.rgb), self.depth.append(obs.depth), self.instances.append(obs.instances)

    def arrays(self):
        return np.stack(self.rgb), np.stack(self.depth), np.stack(self.instances)


def render_eval(distractor_file, n_scenes: int, poses: int, seed: int):
    """-> A (one per pose, repeated), B, C as Frames, all N = n_scenes * poses long."""
    specs = load_distractors(distractor_file)
    a, b, c = Frames.empty(), Frames.empty(), Frames.empty()
    for i in range(n_scenes):
        scene = sample_scene(np.random.default_rng(seed + i), specs)
        clean = sample_scene(np.random.default_rng(seed + i), None)   # same layout, distractors drawn last
        if not scene.distractors:
            continue
        sim, sim_clean = Simulator(scene), Simulator(clean)
        obs = sim.observe()
        rng = np.random.default_rng(seed + i + 1_000_000)
        for _ in range(poses):
            grip = near_pose(rng, scene.distractors[int(rng.integers(len(scene.distractors)))])
            closed = bool(rng.random() < 0.5)
            pose_robot(sim, grip, closed, False), pose_robot(sim_clean, grip, closed, False)
            a.add(obs), b.add(sim.observe()), c.add(sim_clean.observe())
    return a, b, c


def table_mask(depth: np.ndarray, instances: np.ndarray) -> np.ndarray:
    """N,H,W bool: background pixels whose back-projected point lies on the table top."""
    cam = Camera(supersample=1)
    t = depth / cam.forward_cos                                    # ray length from z-depth
    points = cam.position + cam.dirs[None] * t[..., None]          # N,H,W,3
    on_top = (np.abs(points[..., 2]) < TABLE_TOLERANCE_M) & (np.abs(points[..., 0]) <= TABLE_SIZE[0] / 2)
    return on_top & (np.abs(points[..., 1]) <= TABLE_SIZE[1] / 2) & (instances == 0)


def blur(rgb: np.ndarray) -> np.ndarray:
    return np.stack([cv2.GaussianBlur(im, (0, 0), BLUR_SIGMA) for im in rgb])


def errors(pred: np.ndarray, true: np.ndarray, mask: np.ndarray) -> tuple[float, float, int]:
    err = np.abs(pred[mask] - true[mask])
    return float(err.mean()), float((err / true[mask]).mean()), int(mask.sum())


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else float("nan")


def order_accuracy(est_a, est_c, true_a, true_c, inst_a, inst_c) -> dict:
    """Share of distractor-of-A pixels where est and true agree on `depth_A < depth_C`, by what C shows."""
    under = inst_a >= FIRST_DISTRACTOR_ID
    agree = (est_a < est_c) == (true_a < true_c)
    clear = np.abs(true_a - true_c) > ORDER_MARGIN_M
    out = {}
    for name, sel in (("robot", under & (inst_c == ROBOT_ID)), ("background", under & (inst_c != ROBOT_ID))):
        n = int(sel.sum())
        out[name] = {
            "pixels": n, "accuracy": float(agree[sel].mean()) if n else float("nan"),
            "clear_accuracy": float(agree[sel & clear].mean()) if (sel & clear).any() else float("nan"),
            "robot_in_front": float((true_c[sel] < true_a[sel]).mean()) if n else float("nan"),
            "in_front_accuracy": _mean(agree[sel & (true_c < true_a)]),   # C's content truly nearer
            "behind_accuracy": _mean(agree[sel & (true_c >= true_a)]),    # the distractor truly nearer
        }
    return out


def evaluate(estimate, n_scenes: int = 30, poses: int = 6, seed: int = EVAL_SEED) -> dict:
    """estimate: images N,H,W,3 uint8 -> depth N,H,W float32. Returns per-file class errors and order accuracy."""
    results = {}
    for offset, (tag, path) in enumerate((("default", DEFAULT_FILE), ("alt", ALT_FILE))):
        a, b, c = (f.arrays() for f in render_eval(path, n_scenes, poses, seed + offset * 10_000))
        (rgb_a, d_a, i_a), (rgb_b, d_b, i_b), (rgb_c, d_c, i_c) = a, b, c
        est_a = estimate(rgb_a)
        per_class = {}
        for variant, rgb_in in (("sharp", rgb_b), ("blurred", blur(rgb_b))):
            est_b = estimate(rgb_in)
            masks = {name: np.isin(i_b, ids) for name, ids in CLASS_IDS.items()}
            masks[f"distractors ({tag})"] = i_b >= FIRST_DISTRACTOR_ID
            masks["table"] = table_mask(d_b, i_b)
            masks["room (floor, wall)"] = (i_b == 0) & ~masks["table"]
            masks["all pixels"] = np.ones_like(i_b, bool)
            per_class[variant] = {name: errors(est_b, d_b, m) for name, m in masks.items() if m.any()}
        order = {variant: order_accuracy(est_a, estimate(rgb), d_a, d_c, i_a, i_c)
                 for variant, rgb in (("sharp", rgb_c), ("blurred", blur(rgb_c)))}
        results[tag] = {"classes": per_class, "order": order, "frames": len(rgb_b)}
    return results


def format_report(results: dict) -> str:
    lines = ["| distractors | class | MAE sharp (m) | AbsRel sharp | MAE blurred (m) | AbsRel blurred | pixels |",
             "|---|---|---|---|---|---|---|"]
    for tag, res in results.items():
        sharp, blurred = res["classes"]["sharp"], res["classes"]["blurred"]
        for name, (mae, rel, n) in sharp.items():
            bm, br, _ = blurred[name]
            lines.append(f"| {tag} | {name} | {mae:.4f} | {rel:.4f} | {bm:.4f} | {br:.4f} | {n} |")
    lines += ["", "| distractors | C shows | input | order accuracy | clear (> 2 cm) | when C is in front "
              "| when C is behind | C truly in front | pixels |", "|---|---|---|---|---|---|---|---|---|"]
    for tag, res in results.items():
        for variant, by in res["order"].items():
            for what, o in by.items():
                lines.append(f"| {tag} | {what} | {variant} | {o['accuracy']:.4f} | {o['clear_accuracy']:.4f} | "
                             f"{o['in_front_accuracy']:.4f} | {o['behind_accuracy']:.4f} | "
                             f"{o['robot_in_front']:.3f} | {o['pixels']} |")
    return "\n".join(lines)


def main() -> None:
    from shared.settings import Settings

    from services.depth.backends import load_backend

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="checkpoint folder (default: settings.depth_checkpoint)")
    parser.add_argument("--scenes", type=int, default=30, help="scenes per distractor file")
    parser.add_argument("--poses", type=int, default=6, help="gripper poses per scene")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    settings = Settings(torch_threads=args.threads)
    if args.checkpoint:
        settings = Settings(torch_threads=args.threads, depth_checkpoint=args.checkpoint)
    backend = load_backend(settings)
    print(format_report(evaluate(backend.estimate, args.scenes, args.poses)))


if __name__ == "__main__":
    main()
