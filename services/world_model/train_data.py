"""Training data for the world model: loads the dataset contract's shards into memory and samples windows.

Contract (sim/): a folder of `shard_*.npz`, each with obs: N,T+1,H,W,3 uint8 (frame 0 before the first action),
actions: N,T,4 float32, proprio: N,T+1,4 float32, kind: N int8, scene_seed: N int64.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from services.world_model.model.config import NormStats
from shared.constants import GRIPPER_CLOSE_THRESHOLD


@dataclass
class Episodes:
    """obs: N,T+1,H,W,3 uint8; actions: N,T,4; proprio: N,T+1,4; kind: N; scene_seed: N."""

    obs: np.ndarray
    actions: np.ndarray
    proprio: np.ndarray
    kind: np.ndarray
    scene_seed: np.ndarray

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def horizon(self) -> int:
        return self.actions.shape[1]


def load_episodes(folder: Path | Sequence[Path], limit: int | None = None) -> Episodes:
    """One dataset folder, or several whose episodes are concatenated in the order given."""
    folders = [Path(folder)] if isinstance(folder, (str, Path)) else [Path(f) for f in folder]
    shards = []
    for f in folders:
        found = sorted(f.glob("shard_*.npz"))
        if not found:
            raise FileNotFoundError(f"no shard_*.npz in {f}")
        shards += found
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "actions", "proprio", "kind", "scene_seed")}
    for shard in shards:
        with np.load(shard, allow_pickle=False) as z:
            for k in parts:
                parts[k].append(z[k])
    eps = Episodes(**{k: np.concatenate(v) for k, v in parts.items()})
    if eps.obs.dtype != np.uint8 or eps.obs.ndim != 5 or eps.actions.shape[1] + 1 != eps.obs.shape[1]:
        raise ValueError(f"{folder}: shards do not match the dataset contract (or differ in steps)")
    if limit is not None:
        eps = Episodes(**{k: getattr(eps, k)[:limit] for k in parts})
    return eps


def compute_norm_stats(eps: Episodes, min_std: float = 1e-2) -> NormStats:
    a = eps.actions.reshape(-1, eps.actions.shape[-1]).astype(np.float64)
    p = eps.proprio.reshape(-1, eps.proprio.shape[-1]).astype(np.float64)
    return NormStats(
        action_mean=a.mean(0).tolist(), action_std=np.maximum(a.std(0), min_std).tolist(),
        proprio_mean=p.mean(0).tolist(), proprio_std=np.maximum(p.std(0), min_std).tolist(),
    )


class WindowSampler:
    """Samples windows of L = num_hist + K frames (K autoregressive training steps).

    With probability `p_pad` a window starts at an episode's frame 0 with 1..num_hist-1 repeats of it in front
    (what a rollout from a single observation sees); a repeated frame's action is "hold" = its own proprio.
    With probability `p_infer` the history frames' actions are replaced by the next frame's proprio, the
    stand-in a rollout uses when the caller gives no history actions.
    With probability `p_motion` an unpadded window is drawn in proportion to how much its predicted frames
    change (the share of pixels that change, summed over the K trained transitions; see frame_change), so
    big moves and carries, a small part of the data, are trained on more often than hovering.
    With probability `p_event` an unpadded window is drawn among those whose trained transitions attempt a
    grasp or release (see gripper_events): grasps, misses and drops, whose outcome the model must get right.
    """

    def __init__(self, eps: Episodes, num_hist: int, rollout_steps: int, p_pad: float, p_infer: float,
                 p_motion: float = 0.0, p_event: float = 0.0):
        self.eps, self.n, self.length = eps, num_hist, num_hist + rollout_steps
        if self.length > eps.horizon + 1:
            raise ValueError(f"window of {self.length} frames is longer than the episodes ({eps.horizon + 1})")
        self.p_pad, self.p_infer, self.p_motion, self.p_event = p_pad, p_infer, p_motion, p_event
        self.starts = eps.horizon + 2 - self.length  # window start positions per episode
        self._window_cdf: np.ndarray | None = None
        self._event_windows: np.ndarray | None = None
        if p_motion > 0:
            flat = self._per_window(frame_change(eps.obs)).ravel().astype(np.float64)
            cdf = np.cumsum(flat if flat.sum() > 0 else np.ones_like(flat))  # nothing moves: uniform
            self._window_cdf = cdf / cdf[-1]
        if p_event > 0:
            self._event_windows = np.flatnonzero(self._per_window(gripper_events(eps.actions, eps.proprio)))

    def _per_window(self, per_transition: np.ndarray) -> np.ndarray:
        """N,T per-transition values -> N,starts: their sum over each window's trained transitions
        (the first is frame start+num_hist-1 -> start+num_hist)."""
        first = self.n - 1
        return np.stack([per_transition[:, s + first : s + self.length - 1].sum(1) for s in range(self.starts)], 1)

    @property
    def windows_per_epoch(self) -> int:
        return len(self.eps) * self.starts

    def indices(self, rng: np.random.Generator) -> tuple[int, np.ndarray]:
        """-> (episode, L frame indices into it, with repeats when padded)."""
        if self.n > 1 and rng.random() < self.p_pad:
            n_pad = int(rng.integers(1, self.n))
            return int(rng.integers(0, len(self.eps))), np.concatenate([np.zeros(n_pad, int), np.arange(self.length - n_pad)])
        draw = rng.random() if self.p_event + self.p_motion > 0 else 1.0  # no draw: the stream of older configs
        if self._event_windows is not None and len(self._event_windows) and draw < self.p_event:
            episode, start = divmod(int(rng.choice(self._event_windows)), self.starts)
        elif self._window_cdf is not None and draw < self.p_event + self.p_motion:
            flat = min(int(np.searchsorted(self._window_cdf, rng.random(), side="right")), len(self._window_cdf) - 1)
            episode, start = divmod(flat, self.starts)
        else:
            episode, start = int(rng.integers(0, len(self.eps))), int(rng.integers(0, self.starts))
        return episode, np.arange(start, start + self.length)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """-> obs: B,L,H,W,3 uint8; actions: B,L-1,4 raw; proprio: B,L,4 raw."""
        e = self.eps
        obs, acts, props = [], [], []
        for _ in range(batch_size):
            i, idx = self.indices(rng)
            prop = e.proprio[i, idx]
            act = e.actions[i, np.minimum(idx[:-1], e.horizon - 1)].copy()
            repeat = idx[1:] == idx[:-1]
            act[repeat] = prop[:-1][repeat]
            if rng.random() < self.p_infer:
                act[: self.n - 1] = prop[1 : self.n]
            obs.append(e.obs[i, idx])
            acts.append(act)
            props.append(prop)
        return {"obs": np.stack(obs), "actions": np.stack(acts).astype(np.float32), "proprio": np.stack(props).astype(np.float32)}


def frame_change(obs: np.ndarray, threshold: int = 20, chunk: int = 64) -> np.ndarray:
    """obs: N,T+1,H,W,3 uint8 -> N,T float32: the share of pixels whose largest channel change from frame t
    to t+1 exceeds `threshold` (0-255)."""
    out = np.empty((obs.shape[0], obs.shape[1] - 1), np.float32)
    for s in range(0, len(obs), chunk):
        o = obs[s : s + chunk].astype(np.int16)
        out[s : s + chunk] = (np.abs(o[:, 1:] - o[:, :-1]).max(-1) > threshold).mean((-1, -2))
    return out


GRASP_ATTEMPT_Z = 0.10   # metres: a gripper closing below this height may grasp the pepper (resting on the board)


def gripper_events(actions: np.ndarray, proprio: np.ndarray, max_close_z: float = GRASP_ATTEMPT_Z) -> np.ndarray:
    """actions: N,T,4, proprio: N,T+1,4 -> N,T bool: action t is a grasp attempt (closes an open gripper
    below max_close_z: it grasps or misses) or a release (opens a closed gripper: what it holds drops)."""
    if actions.shape[-1] < 4 or proprio.shape[-1] < 4:      # no gripper (a planar pusher): no grasp events
        return np.zeros(actions.shape[:2], bool)
    close = actions[..., 3] > GRIPPER_CLOSE_THRESHOLD
    was_closed = proprio[:, :-1, 3] > GRIPPER_CLOSE_THRESHOLD
    return (close & ~was_closed & (actions[..., 2] < max_close_z)) | (~close & was_closed)
