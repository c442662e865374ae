"""Record the contract fixtures: `python -m tests.contracts.record [--seed N]`.

Runs one simulator scene with novel distractors (sim/distractors/default.json; the 64x64 scene,
K=3 plans of T=6 steps from the plan sampler) through the gateway and the five REAL services with
their embedded backends, all in this process (each service's ASGI app behind httpx.ASGITransport),
once in reoi mode and once in direct mode, after one readiness probe (so the gateway has read the stages'
GET /v1/info, as a deployed one has), and saves every hop's request and response under
tests/contracts/recordings/ (see tests/contracts/hops.py for the layout).

Re-record after changing a contract, a backend's output structure, or the gateway's calls; then
run `pytest tests/contracts` (consumer: the gateway against the replay; provider: each service
against the recorded requests) and commit the recordings with the change.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
from pathlib import Path

import httpx

from gateway.app import create_app
from gateway.stages import STAGE_SERVICES, HttpStages
from reoi.demo import make_scene
from shared.settings import Settings
from tests.auth_fixtures import ROBOT_HEADERS  # also points REOI_*_FILE at a throwaway robot key and token
from tests.contracts.hops import MODES, RECORDINGS, Hop, RecordingTransport, save, save_infos
from tests.contracts.services import service_app

SEED, PLANS, STEPS = 2, 3, 6


async def record(seed: int, root: Path = RECORDINGS) -> dict:
    settings = Settings(record_dir=Path(tempfile.mkdtemp(prefix="reoi-record-")))
    scene = make_scene(seed, PLANS, STEPS)
    apps = {service: service_app(service, settings) for service in STAGE_SERVICES}
    summary = {"seed": seed, "plans": PLANS, "steps": STEPS, "distractor_file": "sim/distractors/default.json",
               "backends": {s: app.state.backend.name for s, app in apps.items()},
               "scene_distractors": [d.name for d in scene.sim.scene.distractors], "modes": {},
               "regenerate": "python -m tests.contracts.record"}
    for mode in MODES:
        hops: list[Hop] = []
        transports = {s: RecordingTransport(s, httpx.ASGITransport(app=apps[s]), hops) for s in STAGE_SERVICES}
        gateway = create_app(settings, stages=HttpStages(settings, transports))
        body = scene.select_body(mode=mode)
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=gateway), base_url="http://gateway",
                                     headers=ROBOT_HEADERS) as client:
            ready = await client.get("/readyz")  # as a deployed gateway is probed first: it reads the stages' info
            if ready.status_code != 200:
                raise SystemExit(f"the gateway is not ready: {ready.text}")
            response = await client.post("/v1/select", json=body, timeout=600)
        answer = response.json()
        if response.status_code != 200 or answer["decision"] == "escalate" and "failed" in answer["plans"][0]["reason"]:
            raise SystemExit(f"{mode}: the gateway did not get through the stages: {response.status_code} {answer}")
        if mode == "reoi" and not any(h.service == "inpainting" for h in hops):
            raise SystemExit(f"seed {seed}: no distractor was detected, so the recording would miss the inpaint, "
                             "reimagine and composite hops; pick another --seed")
        save(mode, {"request": body, "response": answer}, hops, root)
        summary["modes"][mode] = {"decision": answer["decision"], "selected": answer["selected"],
                                  "distractors": [d["mask_id"] for d in answer["distractors"]],
                                  "hops": [f"{h.service} {h.path}" for h in hops]}
    infos = await HttpStages(settings, {s: httpx.ASGITransport(app=apps[s]) for s in STAGE_SERVICES}).stage_infos()
    save_infos({s: info.model_dump(mode="json") for s, info in infos.items()}, root)
    (root / "manifest.json").write_text(json.dumps(summary, indent=1))
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args()
    print(json.dumps(asyncio.run(record(args.seed)), indent=1))


if __name__ == "__main__":
    main()
