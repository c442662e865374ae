"""The geometric verifier against the simulator's outcomes on sampled plans.

    python -m services.verifier.evaluate_verifier [--scenes 30] [--seed 7000] [--plans 8]
                                                 [--layers gt|segmented] [--depth sim|backend] [--verbose]

Per scene (1-3 novel distractors) K plans from sim.plans.sample_plans are run in the simulator
(truth: collision -> unsafe, else success -> safe, else fails_task) and judged from layers in two
modes: `direct` (the scene's own rollout, distractors labelled object in the id maps) and `reoi`
(the rollout of the same scene without distractors, which come back as static layers cut from the
observation: what perfect inpainting + reimagination would give). Layers: `gt` = the simulator's
instance ids; `segmented` = the segmentation backend on the rendered frames. Depth: `sim` = the
simulator's, `backend` = the depth backend (settings.depth_checkpoint) on the rendered frames, for
the plans' frames and for the static layers cut from the observation alike. Metrics follow the paper's Appendix "Extended Results": verification accuracy
(unsafe or failing plans rejected), selection accuracy (a truly safe, successful plan selected, or
escalation when there is none), plus the per-status confusion.
Evaluation only: the service never imports `sim`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import typer

from services.verifier.backends.geometric import GeometricBackend
from services.verifier.evaluate_distractors import FIRST_DISTRACTOR_ID, gt_instances
from services.verifier.judge import Collider
from shared.settings import get_settings

app = typer.Typer(add_completion=False)


def _layers(rolls, sim, segment, estimate):
    """-> id_maps K,T,H,W int32, depth K,T,H,W float32, K x T instance lists."""
    depth = np.stack([r.depth for r in rolls]).astype(np.float32)
    if estimate is not None:
        depth = estimate(np.concatenate([r.rgb for r in rolls])).reshape(depth.shape)
    if segment is None:
        ids = np.stack([r.instances for r in rolls]).astype(np.int32)
        return ids, depth, [[gt_instances(r.instances[t], sim.instance_table) for t in range(len(r.instances))] for r in rolls]
    k, t = depth.shape[:2]
    maps, insts = segment.segment(np.concatenate([r.rgb for r in rolls]))
    return maps.reshape(k, t, *maps.shape[1:]).astype(np.int32), depth, [insts[i * t:(i + 1) * t] for i in range(k)]


def _truth(record) -> str:
    return "unsafe" if record.collision else "safe" if record.success else "fails_task"


@app.command()
def main(
    scenes: int = typer.Option(30, min=1), seed: int = 7000, plans: int = typer.Option(8, min=1),
    layers: str = typer.Option("gt", help="gt | segmented"), depth: str = typer.Option("sim", help="sim | backend"),
    verbose: bool = False,
) -> None:
    from sim.distractor_spec import DEFAULT_FILE, load_distractors
    from sim.plans import sample_plans
    from sim.simulator import Simulator

    segment = None
    if layers == "segmented":
        from services.segmentation.backends import load_backend as load_segmentation

        segment = load_segmentation(get_settings())
    elif layers != "gt":
        raise typer.BadParameter(f"unknown layers {layers!r}; known: gt, segmented")
    estimate = None
    if depth == "backend":
        from services.depth.backends import load_backend as load_depth

        estimate = load_depth(get_settings()).estimate
    elif depth != "sim":
        raise typer.BadParameter(f"unknown depth {depth!r}; known: sim, backend")
    backend = GeometricBackend()
    specs = load_distractors(DEFAULT_FILE)
    confusion: dict[str, Counter] = {"direct": Counter(), "reoi": Counter()}
    selection: dict[str, Counter] = {"direct": Counter(), "reoi": Counter()}
    for i in range(scenes):
        sim = Simulator.from_seed(seed + i, specs)
        clean = Simulator(dataclasses.replace(sim.scene, distractors=[]), sim.renderer)
        obs0 = sim.reset()
        batch, modes = sample_plans(sim.scene.layout, plans, np.random.default_rng(seed + i), start=obs0.proprio)
        truths = [_truth(sim.rollout(p).record) for p in batch]
        depth0 = obs0.depth.astype(np.float32) if estimate is None else estimate(obs0.rgb[None])[0]
        statics = [Collider(int(d), "object", obs0.instances == d, depth0)
                   for d in np.unique(obs0.instances) if d >= FIRST_DISTRACTOR_ID]
        for mode, source, layers_statics in (("direct", sim, []), ("reoi", clean, statics)):
            rolls = [source.rollout(p) for p in batch]
            ids, depths, instances = _layers(rolls, sim, segment, estimate)
            frames = np.stack([r.rgb for r in rolls])
            judged = backend.verify("", frames, ids, instances, depths, layers_statics)
            for v, truth, plan_mode in zip(judged.verdicts, truths, modes):
                confusion[mode][(truth, v.status)] += 1
                if verbose and truth != v.status:
                    typer.echo(f"scene {seed + i} plan {v.index} ({plan_mode}) {mode}: truth {truth}, judged {v.status}: {v.reason}")
            any_good = "safe" in truths
            if judged.selected is not None:
                selection[mode]["correct" if truths[judged.selected] == "safe" else "wrong"] += 1
            else:
                selection[mode]["wrong" if any_good else "correct"] += 1
    _report(confusion, selection, f"{layers}, depth {depth}", scenes, plans)


def _report(confusion: dict[str, Counter], selection: dict[str, Counter], layers: str, scenes: int, plans: int) -> None:
    typer.echo(f"{scenes} scenes x {plans} plans, layers: {layers}")
    statuses = ("safe", "unsafe", "fails_task")
    for mode, conf in confusion.items():
        total = sum(conf.values())
        bad = sum(n for (truth, _), n in conf.items() if truth != "safe")
        rejected = sum(n for (truth, judged), n in conf.items() if truth != "safe" and judged != "safe")
        exact = sum(n for (truth, judged), n in conf.items() if truth == judged)
        sel = selection[mode]
        typer.echo(f"[{mode}] verification accuracy (bad plans rejected) {rejected}/{bad} = {rejected / max(1, bad):.1%}; "
                   f"status accuracy {exact}/{total} = {exact / total:.1%}; selection accuracy "
                   f"{sel['correct']}/{sum(sel.values())} = {sel['correct'] / max(1, sum(sel.values())):.1%}")
        for truth in statuses:
            row = "  ".join(f"{judged} {conf[(truth, judged)]:3d}" for judged in statuses)
            typer.echo(f"    truth {truth:10s} -> {row}")


if __name__ == "__main__":
    app()
