"""ChunkPolicyAdapter: a LeRobot-style chunk policy (stand-ins) -> K plans in the spec's action space."""

from __future__ import annotations

import numpy as np
import pytest

from reoi.policy import ChunkPolicyAdapter
from shared.spec import load_spec

SPEC = load_spec("kitchen").info()


class ChunkPolicy:
    """predict_action_chunk -> 1,T,4 (batch dim, as LeRobot's), a new sample per call; values may leave the bounds."""

    def __init__(self, chunk: int = 10, scale: float = 0.3):
        self.rng, self.chunk, self.scale, self.resets = np.random.default_rng(0), chunk, scale, 0

    def reset(self):
        self.resets += 1

    def predict_action_chunk(self, batch):
        return self.rng.normal(0.2, self.scale, (1, self.chunk, 4))


class StepPolicy:
    """select_action -> 1,A, one action per call (LeRobot's queue)."""

    def __init__(self):
        self.t = 0

    def reset(self):
        self.t = 0

    def select_action(self, batch):
        self.t += 1
        return np.array([[0.0, 0.0, 0.05 * self.t, 0.0]])


def test_chunks_become_k_plans_inside_the_bounds():
    policy = ChunkPolicy()
    plans = ChunkPolicyAdapter(policy, SPEC, horizon=8).plans({"observation.state": np.zeros(4)}, k=5)
    assert plans.shape == (5, 8, 4) and plans.dtype == np.float32 and policy.resets == 5
    assert (plans >= np.array(SPEC.action.low, np.float32)).all() and (plans <= np.array(SPEC.action.high, np.float32)).all()
    assert len({plans[i].tobytes() for i in range(5)}) == 5          # K samples, K different plans


def test_select_action_policies_are_stepped_for_the_horizon():
    plans = ChunkPolicyAdapter(StepPolicy(), SPEC, horizon=4).plans({}, k=2)
    assert np.allclose(plans[0, :, 2], [0.05, 0.1, 0.15, 0.2]) and np.allclose(plans[0], plans[1])


def test_mismatches_are_refused():
    with pytest.raises(ValueError, match="outside"):
        ChunkPolicyAdapter(ChunkPolicy(scale=3.0), SPEC, horizon=8, clip=False).plans({}, k=1)
    with pytest.raises(ValueError, match="chunk has 4 steps"):
        ChunkPolicyAdapter(ChunkPolicy(chunk=4), SPEC, horizon=8).plans({}, k=1)
    with pytest.raises(ValueError, match="4-d actions.*to_spec"):
        ChunkPolicyAdapter(ChunkPolicy(), SPEC, horizon=8, to_spec=lambda c: c[:, :2]).plans({}, k=1)
    with pytest.raises(ValueError, match="horizon must be 1..32"):
        ChunkPolicyAdapter(ChunkPolicy(), SPEC, horizon=40)
    with pytest.raises(ValueError, match="k must be"):
        ChunkPolicyAdapter(ChunkPolicy(), SPEC, horizon=8).plans({}, k=33)
    with pytest.raises(TypeError):
        ChunkPolicyAdapter(object(), SPEC, horizon=8)
