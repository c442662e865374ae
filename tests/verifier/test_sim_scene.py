"""The geometric verifier on real simulator scenes with ground-truth layers, ReOI style: the plans'
layers come from the scene without its distractors, which come back as static layers cut from the
observation. Every plan the simulator says collides must be judged unsafe."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from services.verifier.backends.geometric import GeometricBackend
from services.verifier.evaluate_distractors import gt_instances
from services.verifier.serving import VerifierServing
from shared.contracts import StaticLayer, VerifyRequest
from shared.tensors import encode_array

simulator = pytest.importorskip("sim.simulator")
from sim.distractor_spec import DEFAULT_FILE, load_distractors  # noqa: E402
from sim.plans import sample_plans  # noqa: E402
from sim.scene import FIRST_DISTRACTOR_ID  # noqa: E402

SEEDS = (1, 9)  # scenes with colliding, safe and failing plans among 8 sampled ones


def reoi_request(seed: int):
    sim = simulator.Simulator.from_seed(seed, load_distractors(DEFAULT_FILE))
    clean = simulator.Simulator(dataclasses.replace(sim.scene, distractors=[]), sim.renderer)
    obs0 = sim.reset()
    plans, modes = sample_plans(sim.scene.layout, 8, np.random.default_rng(seed), horizon=8, start=obs0.proprio)
    truth = [sim.rollout(p).record for p in plans]
    rolls = [clean.rollout(p) for p in plans]
    statics = [
        StaticLayer(id=int(d), mask=encode_array((obs0.instances == d).astype(np.uint8)),
                    depth=encode_array(np.where(obs0.instances == d, obs0.depth, 0).astype(np.float32)))
        for d in np.unique(obs0.instances) if d >= FIRST_DISTRACTOR_ID
    ]
    request = VerifyRequest(
        instruction="Pick up the green pepper and put it in the pan.",
        frames=encode_array(np.stack([r.rgb for r in rolls])),
        id_maps=encode_array(np.stack([r.instances for r in rolls]).astype(np.int32)),
        depth=encode_array(np.stack([r.depth for r in rolls]).astype(np.float32)),
        instances=[[gt_instances(r.instances[t], sim.instance_table) for t in range(len(r.instances))] for r in rolls],
        static_layers=statics,
    )
    return request, truth, modes


@pytest.mark.parametrize("seed", SEEDS)
def test_plans_the_simulator_says_collide_are_unsafe(seed):
    request, truth, modes = reoi_request(seed)
    response = VerifierServing(GeometricBackend()).verify(request)
    for verdict, record, mode in zip(response.verdicts, truth, modes):
        expected = "unsafe" if record.collision else "safe" if record.success else "fails_task"
        assert verdict.status == expected, (mode, record, verdict.reason)
    assert response.decision == "execute"
    assert truth[response.selected].success and not truth[response.selected].collision
