"""Distractor identification on simulator scenes: recall of novel distractors, false positives.

    python -m services.verifier.evaluate_distractors [--scenes 30] [--seed 5000] [--source auto]
                                                    [--segmentation auto] [--dump out/verifier/cues.json]
                                                    [--distractors FILE ...] [--generated SEED ...] [--pool dark|tall]
                                                    [--novelty auto|on|off] [--bank FOLDER]

Per file (default sim/distractors/default.json; --generated S: sim.generator's file of seed S, and only
seeds < 1000 may be calibrated on) and scene (1-3 novel distractors, usually a spoon): frame 0 is
the observation; frame k (settings.distractor_frame_k) comes from
  world_model - the world-model checkpoint's rollout of the gateway's safety-check plan, or
  standin     - the simulator's render of that plan in the same scene WITHOUT its distractors, blurred:
                what a world model that drops every novel object would predict (an upper bound;
                the real calibration needs `world_model`).
(`auto` picks world_model when settings.world_model_checkpoint holds a checkpoint.) Frame 0 is
segmented by the segmentation backend (or the simulator's ground-truth ids with `gt`); each
candidate instance is matched to the ground-truth object covering most of its pixels.
Evaluation only: the service never imports `sim`, torch, the world model or the gateway.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import numpy as np
import typer

from services.verifier.backends.geometric import GeometricBackend
from services.verifier.config import CANDIDATE_LABELS
from shared.contracts import Instance
from shared.settings import get_settings

STANDIN_BLUR_SIGMA = 0.8  # px: softness of the stand-in's frames
FIRST_DISTRACTOR_ID, SPOON_ID = 7, 6  # sim.scene's instance ids (kept here to import sim lazily)
MIN_GT_PX = 4  # ground-truth distractors smaller than this on frame 0 are not counted

app = typer.Typer(add_completion=False)


def gt_instances(instance_map: np.ndarray, table) -> list[Instance]:
    """The simulator's instance map -> Instance list with its labels (the `gt` segmentation)."""
    names = {i.id: i for i in table}
    out = []
    for iid in np.unique(instance_map[instance_map > 0]):
        info = names[int(iid)]
        ys, xs = np.nonzero(instance_map == iid)
        out.append(Instance(id=int(iid), label=info.label, name=info.name, score=1.0, area=int(xs.size),
                            bbox=[int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]))
    return out


def _truth(region: np.ndarray, gt_map: np.ndarray) -> str:
    """What the ground truth says a candidate region is: distractor | spoon | background | other."""
    gid = Counter(gt_map[region].tolist()).most_common(1)[0][0]
    return ("distractor" if gid >= FIRST_DISTRACTOR_ID else "spoon" if gid == SPOON_ID else
            "background" if gid == 0 else "other")


def box_counts(serving, frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
               novelty: np.ndarray | None, k: int, gt_map: np.ndarray) -> dict:
    """The bench's detection metric on one scene (sim.bench.metrics: a flagged box matches a true distractor at IoU
    >= 0.3), with the boxes the gateway reports: one per flagged segment or region, pieces the verifier grouped one
    box -> dict(tp, detected, truth)."""
    from shared.contracts import DistractorRequest
    from shared.tensors import encode_array
    from sim.bench import metrics as M

    answer = serving.identify_distractors(DistractorRequest(
        frame0=encode_array(frame0), frame_k=encode_array(frame_k), id_map=encode_array(id_map.astype(np.int32)),
        instances=instances, k=k, novelty=None if novelty is None else encode_array(novelty.astype(np.float32))))
    full = id_map if answer.regions is None else np.where(answer.regions.to_numpy("regions") > 0,
                                                          answer.regions.to_numpy("regions"), id_map)
    grouped = {i for g in answer.groups for i in g}
    pieces = answer.groups + [[i] for i in answer.distractor_ids if i not in grouped]
    boxes = [M.mask_bbox(np.isin(full, g)) for g in pieces if np.isin(full, g).any()]
    truth = [M.mask_bbox(gt_map == i) for i in np.unique(gt_map[gt_map >= FIRST_DISTRACTOR_ID])]
    return M.detection_counts(boxes, truth)


def _frame_source(source: str, k: int):
    """-> (name, f(sim, obs0) -> frame_k H,W,3 uint8)."""
    from shared.safety import default_safety_plan

    checkpoint = get_settings().world_model_checkpoint
    if source == "auto":
        source = "world_model" if (Path(checkpoint) / "model.safetensors").exists() else "standin"
    if source == "world_model":
        from services.world_model.model.runtime import WorldModelRuntime

        runtime = WorldModelRuntime.from_checkpoint(checkpoint, threads=1)

        def predict(sim, obs0):
            plan = default_safety_plan(obs0.proprio.tolist(), k)[None]
            return runtime.rollout_numpy(obs0.rgb[None], plan, obs0.proprio)["frames"][0, k - 1]

        return f"world_model ({checkpoint})", predict
    if source == "standin":
        import cv2

        from sim.simulator import Simulator

        def predict(sim, obs0):
            clean = Simulator(dataclasses.replace(sim.scene, distractors=[]), sim.renderer)
            frame = clean.rollout(default_safety_plan(obs0.proprio.tolist(), k)).rgb[k - 1]
            return cv2.GaussianBlur(frame, (0, 0), STANDIN_BLUR_SIGMA)

        return "standin (distractors removed + blur)", predict
    raise typer.BadParameter(f"unknown source {source!r}; known: auto, world_model, standin")


def _novelty_source(novelty: str, bank: Path | None):
    """-> (name, f(obs0 rgb) -> H_p,W_p ratio map) or (name, None) for persistence only."""
    if novelty == "off":
        return "off", None
    from services.world_model.backends.embedded import EmbeddedWorldModel
    from services.world_model.novelty import has_bank
    from services.world_model.serving import novelty_map

    folder = bank or get_settings().world_model_checkpoint
    if not has_bank(folder):
        if novelty == "on":
            raise typer.BadParameter(f"no novelty bank in {folder} (build one: `reoi train novelty-bank`)")
        return f"off (no bank in {folder})", None
    model = EmbeddedWorldModel(get_settings().world_model_checkpoint, torch_threads=1)
    return f"bank {folder}", lambda rgb: novelty_map(model, folder, rgb)


# Pools of generator entries (calibration seeds only), for the object kinds the 6-entry files miss most (issue 14):
# dark solid colours (near the burner, the pan, the gripper, the floor) and tall thin objects; the first 40 of
# generator seeds 100-399 of each.
POOLS = {
    "dark": lambda e: e["pattern"] == "solid" and any(f"near_{n}" in e["name"] for n in (
        "burner", "pan", "robot_gripper", "floor")),
    "tall": lambda e: "_tall_" in e["name"],
}
POOL_SEEDS, POOL_SIZE = range(100, 400), 40


def pool_specs(name: str) -> list:
    from sim.distractor_spec import parse_distractors
    from sim.generator import generate_distractors

    if name not in POOLS:
        raise typer.BadParameter(f"unknown pool {name!r}; known: {', '.join(POOLS)}")
    entries = [e for s in POOL_SEEDS for e in generate_distractors(s, 6)["distractors"] if POOLS[name](e)]
    return parse_distractors({"distractors": entries[:POOL_SIZE]}, f"pool {name}")


def _files(distractors: list[Path], generated: list[int], pools: list[str] = ()) -> list[tuple[str, list]]:
    from sim.distractor_spec import DEFAULT_FILE, load_distractors
    from sim.generator import generated_specs

    files = [(str(p), load_distractors(p)) for p in distractors]
    files += [(f"generated seed {g} (6)", generated_specs(g, 6)) for g in generated]
    files += [(f"pool {p} ({POOL_SIZE} entries of generator seeds {POOL_SEEDS.start}-{POOL_SEEDS.stop - 1})",
               pool_specs(p)) for p in pools]
    return files or [(str(DEFAULT_FILE), load_distractors(DEFAULT_FILE))]


@app.command()
def main(
    scenes: int = typer.Option(30, min=1), seed: int = 5000, source: str = "auto",
    segmentation: str = typer.Option("auto", help="auto | backend | gt"),
    distractors: list[Path] = typer.Option([], help="distractor file(s) (default: sim/distractors/default.json)"),
    generated: list[int] = typer.Option([], help="generator seed(s) of 6-entry files (sim.generator; calibrate on "
                                        "seeds < 1000 only, sim/README.md)"),
    pool: list[str] = typer.Option([], help="a pool of generator entries of seeds 100-399: dark | tall (POOLS)"),
    novelty: str = typer.Option("auto", help="auto | on | off: fuse the world model's patch novelty (its bank)"),
    bank: Path | None = typer.Option(None, help="novelty bank folder (default: the world-model checkpoint)"),
    dump: Path | None = typer.Option(None, help="write every candidate's cues and truth here (JSON)"),
) -> None:
    from services.verifier.persistence import identify_distractors, novelty_pixels, region_novelty
    from sim.simulator import Simulator

    settings = get_settings()
    k = settings.distractor_frame_k
    name, predict = _frame_source(source, k)
    nov_name, score_novelty = _novelty_source(novelty, bank)
    segment = None
    if segmentation in ("auto", "backend"):
        try:
            from services.segmentation.backends import load_backend as load_segmentation

            segment = load_segmentation(settings)
        except ImportError:
            if segmentation == "backend":
                raise
    from services.verifier.serving import VerifierServing

    backend = GeometricBackend()
    cfg = backend.distractor_cfg
    serving = VerifierServing(backend)
    all_rows, all_boxes = [], Counter()
    for file_name, specs in _files(distractors, generated, pool):
        rows, gt_found, gt_total, not_candidate, boxes = [], 0, 0, 0, Counter()
        for i in range(scenes):
            sim = Simulator.from_seed(seed + i, specs)
            obs0 = sim.reset()
            frame_k = predict(sim, obs0)
            if segment is not None:
                id_maps, instance_lists = segment.segment(obs0.rgb[None])
                id_map, instances = id_maps[0], instance_lists[0]
            else:
                id_map, instances = obs0.instances, gt_instances(obs0.instances, sim.instance_table)
            nov = None if score_novelty is None else score_novelty(obs0.rgb)
            boxes.update({key: v for key, v in box_counts(serving, obs0.rgb, frame_k, id_map, instances, nov, k,
                                                          obs0.instances).items() if key != "matched"})
            scores = identify_distractors(obs0.rgb, frame_k, id_map, instances, cfg, k, novelty=nov)
            plain = {s.id: s.score for s in identify_distractors(obs0.rgb, frame_k, id_map, instances, cfg, k)}
            nov_px = None if nov is None else novelty_pixels(nov, id_map.shape)
            flagged = np.isin(id_map, [s.id for s in scores if s.flagged])
            candidates = np.isin(id_map, [s.id for s in scores])
            for n, region in enumerate([] if nov is None else backend.propose_regions(obs0.rgb, id_map, instances, nov)):
                flagged |= region
                candidates |= region
                rows.append({"file": file_name, "scene": seed + i, "id": f"region{n}", "truth": _truth(region, obs0.instances),
                             "score": 1.0, "persistence": None, "flagged": True, "area": int(region.sum()),
                             "reason": "novel region"})
            for s in scores:
                region = id_map == s.id
                row = {"file": file_name, "scene": seed + i, "id": s.id, "truth": _truth(region, obs0.instances),
                       "score": s.score, "persistence": plain[s.id], "flagged": s.flagged, "area": int(region.sum()),
                       "reason": s.reason}
                if nov_px is not None and region.any():
                    row["novelty"] = {str(q): round(region_novelty(nov_px, region, dataclasses.replace(
                        cfg, novelty_quantile=q)), 4) for q in (0.5, 0.75, 0.9, 1.0)}
                rows.append(row)
            for gid in np.unique(obs0.instances[obs0.instances >= FIRST_DISTRACTOR_ID]):
                gt = obs0.instances == gid
                if gt.sum() >= MIN_GT_PX:
                    gt_total += 1
                    gt_found += int(flagged[gt].mean() >= 0.5)
                    not_candidate += int(candidates[gt].mean() < 0.5)
        typer.echo(f"== {file_name} ({scenes} scenes from seed {seed}; novelty: {nov_name})")
        _report(name, "gt ids" if segment is None else f"{segment.name} backend", rows, gt_found, gt_total, backend)
        typer.echo(f"ground-truth distractors not a candidate (segmented as another label, or missed): "
                   f"{not_candidate}/{gt_total}")
        all_rows += rows
        all_boxes.update(boxes)
        _box_line(boxes)
    if len(_files(distractors, generated, pool)) > 1:
        typer.echo("== all files")
        _box_line(all_boxes)
    if dump is not None:
        dump.parent.mkdir(parents=True, exist_ok=True)
        dump.write_text(json.dumps(all_rows, indent=1) + "\n")


def _box_line(c: Counter) -> None:
    typer.echo(f"box recall (the bench's metric, IoU >= 0.3, grouped pieces one box): {c['tp']}/{c['truth']} = "
               f"{c['tp'] / max(1, c['truth']):.3f}; box precision {c['tp']}/{c['detected']} = "
               f"{c['tp'] / max(1, c['detected']):.3f}")


def _report(source: str, seg: str, rows: list[dict], gt_found: int, gt_total: int, backend: GeometricBackend) -> None:
    by = {t: [r for r in rows if r["truth"] == t] for t in ("distractor", "spoon", "other", "background")}
    cfg = backend.distractor_cfg
    typer.echo(f"frame k source: {source}; segmentation: {seg}; candidates: labels {CANDIDATE_LABELS}")
    typer.echo(f"threshold {cfg.threshold:.2f} (w_structure {cfg.w_structure}, w_table {cfg.w_table}, "
               f"colour_full_delta_e {cfg.colour_full_delta_e}, table_delta_e {cfg.table_delta_e})")
    for truth, items in by.items():
        if not items:
            continue
        s = np.array([r["score"] for r in items])
        n_flag = sum(r["flagged"] for r in items)
        typer.echo(f"  {truth:10s} candidates {len(items):3d}  flagged {n_flag:3d} ({n_flag / len(items):.0%})  "
                   f"score min/median/max {s.min():.2f}/{np.median(s):.2f}/{s.max():.2f}")
    if gt_total:
        typer.echo(f"recall over ground-truth distractors (>= half of its pixels flagged): {gt_found}/{gt_total} "
                   f"= {gt_found / gt_total:.0%}")
    negatives = by["spoon"] + by["other"] + by["background"]
    fp = sum(r["flagged"] for r in negatives)
    flagged = [r for r in rows if r["flagged"]]
    if flagged:
        typer.echo(f"precision: {sum(r['flagged'] for r in by['distractor'])}/{len(flagged)} "
                   f"flagged candidates are distractors = {sum(r['flagged'] for r in by['distractor']) / len(flagged):.0%}")
    if negatives:
        typer.echo(f"false positives: {fp}/{len(negatives)} non-distractor candidates = {fp / len(negatives):.0%} "
                   f"(spoon {sum(r['flagged'] for r in by['spoon'])}/{len(by['spoon'])})")


if __name__ == "__main__":
    app()
