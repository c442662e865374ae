"""WorldModelServing answers return_trust from the region beside the checkpoint, 503 when there is none."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi import HTTPException

from services.world_model.backends.base import WorldModelBackend
from services.world_model.serving import WorldModelServing
from services.world_model.trust_region import fit_embedding, fit_trust_region, save_trust_region
from shared.contracts import RolloutRequest
from shared.tensors import encode_array


class FakeBackend(WorldModelBackend):
    name = "fake"

    def __init__(self, checkpoint, latent):
        self.checkpoint, self.latent = checkpoint, latent

    def rollout(self, observations, plans, proprio):
        b, t = plans.shape[:2]
        return {"frames": np.zeros((b, t, 64, 64, 3), np.uint8), "latents": np.zeros((b, t, 4, 6), np.float32),
                "obs_latent": self.latent}


def _request(plans):
    return RolloutRequest(observations=encode_array(np.zeros((1, 64, 64, 3), np.uint8)), plans=encode_array(plans),
                          return_trust=True)


def test_trust_results_per_plan_and_503_without_region(tmp_path):
    rng = np.random.default_rng(0)
    lat, plans = rng.normal(size=(40, 4, 6)).astype(np.float32), rng.uniform(0, 0.3, size=(40, 8, 4)).astype(np.float32)
    serving = WorldModelServing(FakeBackend(tmp_path, lat[0]))
    with pytest.raises(HTTPException) as err:
        serving.rollout(_request(plans[:2]))
    assert err.value.status_code == 503
    emb = fit_embedding(lat, plans, k=4)
    save_trust_region(fit_trust_region(emb.embed(lat, plans), rng.uniform(0, 1, 40), 0.9, embedding=emb), tmp_path)
    answer = serving.rollout(_request(np.stack([plans[0], plans[5] + 0.1])))
    assert len(answer.trust) == 2 and answer.trust[0].in_region and answer.trust[0].distance < 1e-4
    assert not answer.trust[1].in_region and answer.trust[1].distance > answer.trust[1].radius
