"""A robot control loop that asks the gateway which sampled plan to run: observe, sample K plans from the
policy, `Client.select`, execute the chosen plan or stop and escalate.

    python examples/robot_loop.py --url http://127.0.0.1:8000      # a running stack (`reoi up`)
    python examples/robot_loop.py                                    # the gateway app in this process

The robot is the kitchen simulator and the policy a stand-in with LeRobot's `predict_action_chunk`
interface (it samples the simulator's plan modes); a real controller swaps in its camera, its robot
and its policy. Nothing here reaches past the gateway's public API.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from reoi.client import Client, Selection
from reoi.policy import ChunkPolicyAdapter


class StandInPolicy:
    """predict_action_chunk(batch) -> 1,T,4: one sampled plan (a random mode of the simulator's sampler)."""

    def __init__(self, layout, horizon: int, seed: int = 0):
        self.layout, self.horizon, self.rng = layout, horizon, np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def predict_action_chunk(self, batch: dict) -> np.ndarray:
        from sim.plans import sample_plans

        plans, _ = sample_plans(self.layout, 1, self.rng, horizon=self.horizon, start=batch["observation.state"][:3])
        return plans


def run_loop(client: Client, seed: int = 2, steps: int = 2, k: int = 8, horizon: int = 8) -> list[Selection]:
    """Up to `steps` decisions on one simulated scene; stops at the first escalation. -> the selections."""
    from sim.distractor_spec import load_distractors
    from sim.simulator import Simulator
    from shared.settings import REPO_ROOT

    sim = Simulator.from_seed(seed, distractors=load_distractors(REPO_ROOT / "sim" / "distractors" / "default.json"))
    adapter = ChunkPolicyAdapter(StandInPolicy(sim.scene.layout, horizon, seed), client.info().spec, horizon)
    selections = []
    for step in range(steps):
        obs = sim.observe()
        batch = {"observation.image": obs.rgb, "observation.state": obs.proprio}
        plans = adapter.plans(batch, k)
        selection = client.select(observation=obs.rgb, plans=plans, proprio=obs.proprio, mode="reoi")
        selections.append(selection)
        print(f"step {step}: {selection.decision} plan {selection.selected} "
              f"({selection.timings_ms.get('total', 0):.0f} ms, request {selection.request_id})")
        if not selection.execute:
            break                                   # a human takes over
        for action in plans[selection.selected]:
            sim.step(action)
    return selections


@contextmanager
def in_process_client():
    """A Client on the gateway app with every stage in this process (FastAPI's TestClient, no sockets)."""
    from fastapi.testclient import TestClient

    from gateway.app import create_app
    from gateway.local import LocalStages
    from shared.auth import write_ephemeral
    from shared.settings import Settings

    with tempfile.TemporaryDirectory(prefix="reoi-example-secrets-") as secrets:
        keys, token, key = write_ephemeral(Path(secrets), "example-robot")   # this run's own robot key
        settings = Settings(api_keys_file=keys, service_token_file=token)
        with TestClient(create_app(settings, stages=LocalStages(settings))) as http:
            yield Client("http://testserver", api_key=key, http=http)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", help="a running gateway (default: the gateway app in this process)")
    parser.add_argument("--api-key", default=os.environ.get("REOI_API_KEY"),
                        help="robot key for --url (default: $REOI_API_KEY; `reoi keys add NAME`)")
    parser.add_argument("--steps", type=int, default=2)
    parser.add_argument("--plans", type=int, default=8)
    args = parser.parse_args()
    if args.url:
        with Client(args.url, api_key=args.api_key) as client:
            run_loop(client, steps=args.steps, k=args.plans)
    else:
        with in_process_client() as client:
            run_loop(client, steps=args.steps, k=args.plans)


if __name__ == "__main__":
    main()
