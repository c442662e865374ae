"""`reoi demo`: the whole stack on this machine, one decision, and an HTML report.

Starts the six processes (reoi.stack.Stack, embedded backends, free loopback ports, a robot key and
service token of its own that live only as long as the stack), waits for
/readyz, builds a simulator scene with novel distractors (sim/distractors/default.json) and K=8
plans of T=8 steps from the plan sampler, sends one POST /v1/select (return_frames=true) and
writes, under out/demo/:
    request.json    the exact request body sent
    decision.json   the gateway's answer (also printed)
    report.html     self-contained (images as data URLs): observation, detected distractors
                    (numbered overlay + boxes), inpainted observation, and per plan the direct
                    frames (/v1/reimagine mode=direct), the reimagined composited frames, the
                    verdict and reason, and -- it is our simulator -- the true future frames and
                    the true outcome.
    images/*.png    the report's main images, to look at without a browser
then stops the processes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import typer

from shared.settings import REPO_ROOT
from reoi.spec_option import SpecOption, apply_spec

OUT_DIR = REPO_ROOT / "out" / "demo"
DISTRACTOR_FILE = REPO_ROOT / "sim" / "distractors" / "default.json"
# seed 2: one of the scenes whose novel distractor the shipped stages detect (benchmark recall 0.87; seed 3's
# box goes undetected with the retrained world model), so the demo exercises every ReOI stage.
DEMO_SEED, DEMO_PLANS, DEMO_STEPS = 2, 8, 8


@dataclass
class DemoScene:
    sim: Any                # sim.simulator.Simulator, at the observed state
    observation: np.ndarray  # H,W,3 uint8
    proprio: list[float]    # gripper x, y, z, closed
    plans: np.ndarray       # K,T,4 float32
    modes: list[str]        # the sampler's mode name per plan

    def select_body(self, mode: str = "reoi", return_frames: bool = False) -> dict:
        from shared.tensors import encode_png

        return {
            "observation": encode_png(self.observation), "proprio": self.proprio,
            "plans": np.round(self.plans.astype(np.float64), 4).tolist(), "mode": mode, "return_frames": return_frames,
        }

    def true_futures(self) -> list[tuple[np.ndarray, Any]]:
        """Per plan: (frames T,H,W,3 uint8, the simulator's EpisodeRecord) of really executing it."""
        return [(r.rgb, r.record) for r in (self.sim.rollout(plan) for plan in self.plans)]


def make_scene(seed: int | None = None, plans: int = DEMO_PLANS, steps: int = DEMO_STEPS) -> DemoScene:
    """A scene of the current spec's simulator (sim/embodiments.py: the kitchen's, or push's) with novel
    distractors from its default file and `plans` candidate plans of `steps` actions; seed None: its demo seed."""
    from sim.embodiments import current

    emb = current()
    seed = emb.demo_seed if seed is None else seed
    distractors = DISTRACTOR_FILE if emb.name == "kitchen" else emb.distractors
    sim, observation, proprio, sampled, modes = emb.demo_scene(seed, plans, steps, distractors)
    return DemoScene(sim=sim, observation=observation, proprio=proprio, plans=sampled, modes=modes)


# ---- running it --------------------------------------------------------------------------------


def _post(client, path: str, body: dict) -> dict:
    response = client.post(path, json=body)
    if response.status_code != 200:
        from reoi.errors import CliError

        raise CliError(f"{path} answered {response.status_code}: {response.text[:300]} (each service's log is in "
                       f"the demo's logs/ folder)")
    return response.json()


def _without_frames(answer: dict) -> dict:
    plans = [{**p, "frames": f"<{len(p['frames'])} PNGs, see report.html>" if p.get("frames") else None}
             for p in answer["plans"]]
    return {**answer, "plans": plans}


def run_demo(seed: int | None = None, out_dir: Path = OUT_DIR, ready_timeout_s: float = 300.0) -> dict:
    """Start the stack, ask once, write request.json / decision.json / report.html; -> the decision."""
    import httpx

    from reoi.demo_report import write_report
    from reoi.registry import SERVICES
    from reoi.stack import Stack, free_port
    from shared.tensors import encode_array

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scene = make_scene(seed)
    env = {"REOI_RECORD_DIR": str(out_dir / "decisions"), "REOI_STAGE_TIMEOUT_S": "120"}
    ports = {name: free_port() for name in SERVICES}
    print(f"starting {', '.join(SERVICES)} (logs in {out_dir / 'logs'}) ...", flush=True)
    with Stack(SERVICES, ports=ports, log_dir=out_dir / "logs", env=env, ready_timeout_s=ready_timeout_s) as stack:
        with httpx.Client(base_url=stack.urls["gateway"], timeout=600, trust_env=False,
                          headers=stack.robot_headers) as client:
            body = scene.select_body(mode="reoi", return_frames=True)
            (out_dir / "request.json").write_text(json.dumps(body))
            decision = _post(client, "/v1/select", body)
            (out_dir / "decision.json").write_text(json.dumps(decision, indent=1))
            print(json.dumps(_without_frames(decision), indent=1), flush=True)
            reimagine = {k: body[k] for k in ("observation", "proprio", "plans")}
            direct_frames = _post(client, "/v1/reimagine", {**reimagine, "mode": "direct"})
            reoi_frames = _post(client, "/v1/reimagine", {**reimagine, "mode": "reoi"})
            baseline = _post(client, "/v1/select", {**body, "mode": "direct", "return_frames": False})
            client.headers.update(stack.service_headers)  # a stage's route needs the service token, not a robot key
            segmented = _post(client, stack.urls["segmentation"] + "/v1/segment",
                              {"images": encode_array(scene.observation[None]).model_dump(), "return_overlay": True})
    path = write_report(out_dir, scene, decision, baseline, direct_frames, reoi_frames, segmented)
    print(f"wrote {out_dir / 'request.json'}, {out_dir / 'decision.json'} and {path}")
    return decision


def demo(
    seed: int = typer.Option(None, help="simulator scene seed (default: the spec's demo scene, whose distractor "
                             f"is detected; kitchen {DEMO_SEED})"),
    out: Path = typer.Option(OUT_DIR, help="folder for request.json, decision.json, report.html, images/ and logs/"),
    spec: SpecOption = None,
) -> None:
    """Run the six services locally, send one /v1/select for a sim scene with novel distractors, write an HTML report."""
    apply_spec(spec)
    run_demo(seed=seed, out_dir=out)
