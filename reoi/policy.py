"""Turn a policy that samples action chunks into K candidate plans in the spec's action space.

Works with a LeRobot-style policy: `predict_action_chunk(batch) -> (B, T, A) or (T, A)` (one sampled
chunk per call), or else `select_action(batch) -> (B, A) or (A,)` called T times after `reset()`
(LeRobot policies queue a chunk internally and pop one action per call). Arrays may be numpy or
torch tensors (anything `np.asarray` takes, after `.detach().cpu()` where present). Stochastic
policies (diffusion, flow, VAE) give K different plans from K samples.

    adapter = ChunkPolicyAdapter(policy, client.info().spec, horizon=8)
    plans = adapter.plans(batch, k=8)          # K,T,A float32, inside the spec's bounds
    selection = client.select(observation, plans)
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from shared.contracts import SpecInfo


def _numpy(value: Any) -> np.ndarray:
    for step in ("detach", "cpu"):
        if hasattr(value, step):
            value = getattr(value, step)()
    return np.asarray(value, dtype=np.float64)


class ChunkPolicyAdapter:
    """K samples of a chunk policy -> K,T,A plans. `to_spec(chunk: T,A') -> T,A` maps a policy whose actions are
    not already the spec's (e.g. deltas, or other units); `clip` brings values inside the spec's bounds (False:
    an out-of-bounds action raises ValueError naming plan, step and axis)."""

    def __init__(self, policy: Any, spec: SpecInfo, horizon: int,
                 to_spec: Callable[[np.ndarray], np.ndarray] | None = None, clip: bool = True):
        if not 1 <= horizon <= spec.plans.max_steps:
            raise ValueError(f"horizon must be 1..{spec.plans.max_steps} (the spec's max_steps), got {horizon}")
        if not (hasattr(policy, "predict_action_chunk") or hasattr(policy, "select_action")):
            raise TypeError("the policy needs predict_action_chunk(batch) or select_action(batch)")
        self.policy, self.spec, self.horizon, self.to_spec, self.clip = policy, spec, horizon, to_spec, clip

    def _chunk(self, batch: Any) -> np.ndarray:
        if hasattr(self.policy, "reset"):
            self.policy.reset()
        if hasattr(self.policy, "predict_action_chunk"):
            chunk = _numpy(self.policy.predict_action_chunk(batch))
            chunk = chunk[0] if chunk.ndim == 3 else chunk
            if len(chunk) < self.horizon:
                raise ValueError(f"the policy's chunk has {len(chunk)} steps, the horizon is {self.horizon}")
            return chunk[:self.horizon]
        steps = [_numpy(self.policy.select_action(batch)).reshape(-1) for _ in range(self.horizon)]
        return np.stack(steps)

    def plans(self, batch: Any, k: int) -> np.ndarray:
        """K plans of `horizon` actions: K,T,A float32 in the spec's action space."""
        if not 1 <= k <= self.spec.plans.max_plans:
            raise ValueError(f"k must be 1..{self.spec.plans.max_plans} (the spec's max_plans), got {k}")
        action = self.spec.action
        plans = []
        for _ in range(k):
            chunk = self._chunk(batch)
            chunk = self.to_spec(chunk) if self.to_spec is not None else chunk
            if chunk.shape != (self.horizon, action.dim):
                raise ValueError(f"a chunk of shape {chunk.shape} is not {self.horizon} steps of the spec's "
                                 f"{action.dim}-d actions ({', '.join(action.names)}); pass to_spec=")
            plans.append(chunk)
        out = np.stack(plans)
        low, high = np.asarray(action.low), np.asarray(action.high)
        if self.clip:
            return np.clip(out, low, high).astype(np.float32)
        outside = (out < low) | (out > high)
        if outside.any():
            i, t, a = np.argwhere(outside)[0]
            raise ValueError(f"plan {i} step {t}: {action.names[a]}={out[i, t, a]:g} is outside [{low[a]:g}, {high[a]:g}]")
        return out.astype(np.float32)
