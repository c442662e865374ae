"""World-model rollouts against the push simulator on held-out scenes (the push `reoi sim eval-world-model`).

Each held-out scene seed (from EVAL_MASTER_SEED, disjoint from the training manifest's seeds) gets one
bench-sampler plan of mode `push` (8 steps at the candidate plans' pace), rolled out by the simulator and by
the world model from the same first frame, once in the clean scene (in distribution) and once with 1-3
novel distractors from the file (the same scene: distractors are drawn last). Per step: SSIM / PSNR
(shared.metrics), the error inside the distractors' pixels, and where the model puts the block.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.world_model.evaluate import EVAL_MASTER_SEED, _training_seeds, region_mae, save_strip
from sim.dataset import episode_seeds
from sim.distractor_spec import load_distractors
from sim.push import plans as P
from sim.push import scene as S
from sim.push.simulator import PushSimulator
from sim.push.trials import block_centroid


def held_out_seeds(n: int, exclude: set[int]) -> list[int]:
    return [int(s) for s in episode_seeds(EVAL_MASTER_SEED + 1, 2 * n + 8) if int(s) not in exclude][:n]


def simulate(seeds: list[int], steps: int, specs, mode: str = "push") -> dict[str, np.ndarray]:
    """-> obs0: N,2,H,W,3 (clean, with distractors); proprio0: N,2; plans: N,T,2; truth: N,2,T,H,W,3;
    distractor_mask: N,T,H,W."""
    obs0, prop0, plans, truth, masks = [], [], [], [], []
    for seed in seeds:
        dist = PushSimulator(S.random_scene(np.random.default_rng(seed), specs))
        clean = dist.without_distractors()
        plan = P.plan_of_mode(mode, clean.scene, np.random.default_rng([seed, 7]), steps)
        roll_c, roll_d = clean.rollout(plan), dist.rollout(plan)
        obs0.append(np.stack([clean.observe().rgb, dist.observe().rgb]))
        prop0.append(np.asarray(clean.scene.pusher, np.float32))
        plans.append(plan)
        truth.append(np.stack([roll_c.rgb, roll_d.rgb]))
        masks.append(roll_d.instances >= S.FIRST_DISTRACTOR_ID)
    return {"obs0": np.stack(obs0), "proprio0": np.stack(prop0), "plans": np.stack(plans).astype(np.float32),
            "truth": np.stack(truth), "distractor_mask": np.stack(masks)}


def block_error(pred: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """pred, truth: N,T,H,W,3 -> (share of last frames whose prediction shows the block, mean block-centroid
    error in px where both show it)."""
    errs, shown = [], 0
    for p, t in zip(pred, truth):
        ct, cp = block_centroid(t[-1]), block_centroid(p[-1])
        if ct is None:
            continue
        shown += 1
        if cp is not None:
            errs.append(float(np.hypot(cp[0] - ct[0], cp[1] - ct[1])))
    return (len(errs) / shown if shown else float("nan")), (float(np.mean(errs)) if errs else float("nan"))


def evaluate(checkpoint: Path, scenes: int, steps: int, distractor_file: Path, data: Path | None = None,
             threads: int = 1) -> tuple[dict, dict[str, np.ndarray]]:
    from services.world_model.model.runtime import WorldModelRuntime
    from shared.metrics import by_step, psnr, ssim

    rt = WorldModelRuntime.from_checkpoint(checkpoint, threads=threads)
    seeds = held_out_seeds(scenes, _training_seeds(data) if data and Path(data).exists() else set())
    sim = simulate(seeds, steps, load_distractors(distractor_file))
    pred = np.stack([rt.rollout_numpy(sim["obs0"][:, k : k + 1], sim["plans"], proprio=sim["proprio0"], substep_m=0.0)["frames"]
                     for k in range(2)], 1)   # N,2,T,H,W,3
    report: dict = {"scenes": len(seeds), "steps": steps, "plans": "push (sim.push.plans, bench pace)",
                    "checkpoint": str(checkpoint), "distractors": str(distractor_file), "seeds": seeds}
    for k, name in enumerate(("in_distribution", "with_distractors")):
        truth, p = sim["truth"][:, k], pred[:, k]
        copy = np.broadcast_to(sim["obs0"][:, k, None], truth.shape)
        kept, err = block_error(p, truth)
        report[name] = {"ssim_by_step": by_step(ssim(p, truth)), "psnr_by_step": by_step(psnr(p, truth)),
                        "copy_first_frame_ssim_by_step": by_step(ssim(copy, truth)),
                        "distractor_region_mae_by_step": region_mae(p, truth, sim["distractor_mask"]),
                        "block_shown_last_frame": kept, "block_error_px_last_frame": err}
    return report, {**sim, "pred": pred}


if __name__ == "__main__":  # python -m sim.push.evaluate CHECKPOINT [SCENES] [DISTRACTORS] [STRIP.png]
    import json
    import sys

    ckpt = Path(sys.argv[1])
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 24
    dfile = Path(sys.argv[3]) if len(sys.argv) > 3 else Path(__file__).parent / "distractors" / "default.json"
    rep, arrays = evaluate(ckpt, n, 8, dfile, Path("/tmp/pushdata/train"))
    if len(sys.argv) > 4:
        save_strip(arrays, Path(sys.argv[4]))
    print(json.dumps({k: v for k, v in rep.items() if k != "seeds"}, indent=1))
