"""Sub-step rollouts: split each long plan step into short moves the world model predicts well.

The gateway's plans move about one keypoint per step (a lift, a 25 cm carry). The embedded model keeps a
carried pepper through short moves but lets it fade in one long one (sampler plans: the pepper is lost in
113 of 192 last frames in one step per action, 14 with sub-steps of at most 12 cm). So a rollout can split
step t into n_t equal moves along the straight line the robot takes anyway, predict every sub-step, and
return the frames at the plan's steps only.

The robot's step semantics are kept: it moves to the waypoint (at most max_step metres), then applies
the gripper command, so every sub-step but the last holds the previous command's gripper state.
n_t is shared by the batch (one predictor pass per sub-step for all plans): n_t = ceil(longest move / max_m).

Shapes: actions B,T,A raw (kitchen: x, y, z, g); start B,A (the end effector's position and gripper state when
the plan starts) -> (sub_actions B,S,A with S = sum n_t, keep: T indices into S of the plan's steps). The first
`dims` entries are the position (metres; kitchen 3, a planar pusher 2), entry `gripper` the gripper command
(None: no gripper); every other entry is interpolated like the position.
"""

from __future__ import annotations

import math

import torch

from shared.constants import MAX_STEP_DISTANCE


def cap_moves(actions: torch.Tensor, start: torch.Tensor, max_step: float = MAX_STEP_DISTANCE,
              dims: int = 3) -> torch.Tensor:
    """actions: B,T,A, start: B,A -> B,T,A with each waypoint (its first `dims` entries) moved to at most
    max_step metres from the previous (capped) one, as the robot does."""
    out = actions.clone()
    prev = start[:, :dims]
    for t in range(actions.shape[1]):
        delta = out[:, t, :dims] - prev
        dist = delta.norm(dim=-1, keepdim=True)
        scale = torch.where(dist > max_step, max_step / dist.clamp_min(1e-9), torch.ones_like(dist))
        out[:, t, :dims] = prev + delta * scale
        prev = out[:, t, :dims]
    return out


def substep_counts(actions: torch.Tensor, start: torch.Tensor, max_m: float, dims: int = 3,
                   max_step: float = MAX_STEP_DISTANCE) -> list[int]:
    """actions: B,T,A, start: B,A -> T counts n_t = ceil(the batch's longest (capped) move at step t / max_m),
    read from the device in one copy (not one sync per step)."""
    if max_m <= 0:
        raise ValueError(f"max_m must be > 0, got {max_m}")
    actions = cap_moves(actions, start, max_step, dims)
    prev = torch.cat([start[:, None], actions[:, :-1]], 1)                    # B,T,A: where each step starts
    moves = (actions[..., :dims] - prev[..., :dims]).norm(dim=-1).amax(0).tolist()  # T: the batch's longest move
    return [max(1, math.ceil(m / max_m - 1e-6)) for m in moves]


def subdivide(actions: torch.Tensor, start: torch.Tensor, max_m: float, counts: list[int] | None = None, *,
              dims: int = 3, gripper: int | None = 3,
              max_step: float = MAX_STEP_DISTANCE) -> tuple[torch.Tensor, list[int]]:
    """actions: B,T,A, start: B,A -> (sub_actions: B,S,A, keep: T indices of the plan's steps in S).
    counts: the T sub-step counts (default substep_counts of this batch)."""
    if counts is None:
        counts = substep_counts(actions, start, max_m, dims, max_step)
    actions = cap_moves(actions, start, max_step, dims)
    prev = torch.cat([start[:, None], actions[:, :-1]], 1)                    # B,T,A: where each step starts
    subs, keep = [], []
    for t, n in enumerate(counts):
        for j in range(1, n + 1):
            step = prev[:, t] + (actions[:, t] - prev[:, t]) * (j / n)
            if gripper is not None:                                           # gripper acts after the move
                step[:, gripper] = actions[:, t, gripper] if j == n else prev[:, t, gripper]
            subs.append(step)
        keep.append(len(subs) - 1)
    return torch.stack(subs, 1), keep
