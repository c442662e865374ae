"""WorldModelServing: RolloutRequest -> RolloutResponse on a backend, with the input checks.

observations: N_h,H,W,3 uint8 (H,W: the spec's camera) with 1..backend.max_history frames; plans: B,T,A
float32 with A = spec.action.dim, 1 <= B <= spec.plans.max_plans, 1 <= T <= spec.plans.max_steps, finite
and within the spec's action bounds. Any violation is a 422 naming the field.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from fastapi import HTTPException

from shared import deadlines
from shared.batching import ROW_STABLE_PLANS, Alone, Batcher, default_max_wait_ms
from shared.contracts import RolloutRequest, RolloutResponse, TrustResult
from shared.service import BadInput, check_batch
from shared.settings import Settings, get_settings
from shared.spec import TaskSpec, spec_of
from shared.tensors import encode_array, expect_shape

from services.world_model.backends.base import WorldModelBackend


def check_plans(plans: np.ndarray, spec: TaskSpec) -> np.ndarray:
    """plans: B,T,A float32 -> itself, or BadInput('plans', ...) naming the first bad entry."""
    names, limits = spec.action.names, spec.plans
    expect_shape(plans, "plans", (None, None, spec.action.dim), "float32")
    batch, steps = plans.shape[:2]
    if not 1 <= batch <= limits.max_plans:
        raise BadInput("plans", f"need 1..{limits.max_plans} plans, got {batch}")
    if not 1 <= steps <= limits.max_steps:
        raise BadInput("plans", f"need 1..{limits.max_steps} steps per plan, got {steps}")
    if not np.isfinite(plans).all():
        b, t, a = np.argwhere(~np.isfinite(plans))[0]
        raise BadInput("plans", f"plan {b} step {t}: {names[a]} is not a finite number")
    low, high = np.asarray(spec.action.low, np.float32), np.asarray(spec.action.high, np.float32)
    outside = (plans < low) | (plans > high)
    if outside.any():
        b, t, a = np.argwhere(outside)[0]
        raise BadInput("plans", f"plan {b} step {t}: {names[a]}={plans[b, t, a]:g} is outside [{low[a]:g}, {high[a]:g}]")
    return plans


@lru_cache(maxsize=4)
def _load_region(folder: Path, stamp: float):
    from services.world_model.trust_region import load_trust_region

    return load_trust_region(folder)


def trust_results(folder: Path, obs_latent: np.ndarray, plans: np.ndarray) -> list[TrustResult]:
    """obs_latent: P,D, plans: B,T,4 -> per plan TrustResult, from the region stored in `folder` (else 503)."""
    from services.world_model.trust_region import REGION_FILE

    path = Path(folder) / REGION_FILE
    if not path.exists():
        raise HTTPException(status_code=503, detail=f"no trust region in {folder} (build one: `reoi train trust-region`)")
    region = _load_region(Path(folder), path.stat().st_mtime)
    return [TrustResult(in_region=inside, distance=d, radius=region.radius, error_bound=region.error_bound)
            for inside, d in region.check(obs_latent, plans)]


@lru_cache(maxsize=4)
def _load_bank(folder: Path, stamp: float):
    from services.world_model.novelty import NoveltyBank

    return NoveltyBank.load(folder)


def novelty_map(backend: WorldModelBackend, folder: Path | None, observation: np.ndarray) -> np.ndarray | None:
    """observation: H,W,3 uint8 -> H_p,W_p float32 ratio map from the bank stored in `folder`, or None if none is."""
    from services.world_model.novelty import BANK_FILE, has_bank

    if not has_bank(folder):
        return None
    bank = _load_bank(Path(folder), (Path(folder) / BANK_FILE).stat().st_mtime)
    try:
        patches = backend.encode_patches(observation[None])[0]
    except NotImplementedError:       # a backend that does not expose its encoder: no novelty, as without a bank
        return None
    if tuple(patches.shape[:2]) != tuple(bank.grid) or patches.shape[-1] != bank.dim:
        raise HTTPException(status_code=503, detail=f"the novelty bank in {folder} is {bank.grid[0]}x{bank.grid[1]}x"
                            f"{bank.dim}, the encoder gives {'x'.join(map(str, patches.shape))}: rebuild it "
                            "(`reoi train novelty-bank`)")
    return bank.ratio_map(patches)


# backend, observations, plans, proprio, substeps_from (None, or the whole request's plans when plans are rows of it)
RolloutItem = tuple[WorldModelBackend, np.ndarray, np.ndarray, "np.ndarray | None", "np.ndarray | None"]


# Requests of fewer plans run alone: the embedded model's rows come out bit for bit the same in any batch of 8 or
# more plans, while smaller batches differ in the last float bits (a pixel here and there), so a merge could move
# a verdict. (The safety-check rollout, one plan, is the small one.)
MERGE_FLOOR_PLANS = ROW_STABLE_PLANS


def _batch_key(item: RolloutItem):
    backend, rest = item[0], item[1:4]
    key = getattr(backend, "batch_key", None)  # a backend that is no WorldModelBackend (a test fake) runs alone
    if key is None or len(item[2]) < MERGE_FLOOR_PLANS:
        return Alone(id(item))
    return (id(backend), key(*rest))


def _roll_out_together(items: list[RolloutItem]) -> list[dict]:
    backend = items[0][0]
    if not hasattr(backend, "rollout_batch") or (len(items) == 1 and items[0][4] is None):
        return [backend.rollout(*item[1:4]) for item in items]
    return backend.rollout_batch([item[1:] for item in items])


def frames(items: list[RolloutItem]) -> int:
    """Predicted frames of a batch: plans x steps of every request in it."""
    return sum(plans.shape[0] * plans.shape[1] for _, _, plans, *_ in items)


def rollout_batcher(settings: Settings) -> Batcher[RolloutItem, dict]:
    """Merges concurrent rollouts (same backend and batch_key) into one `rollout_batch` call, up to
    world_model_max_batch plans, waiting at most world_model_max_wait_ms for company (unset: 0 on the CPU, 2 ms on
    a card). With world_model_alone_threads above the process's own thread count, a batch of
    world_model_alone_min_frames frames (plans x steps) or more runs on that many intra-op threads while no other
    request waits (the backend's `intra_op_threads`, if it has one), unless the backend rolls batches out in parts
    on threads of its own (`row_threads` above 1: EmbeddedWorldModel)."""
    base = settings.world_model_torch_threads or settings.torch_threads
    alone = settings.world_model_alone_threads if (settings.world_model_alone_threads or 0) > base else None

    def run(items: list[RolloutItem]) -> list[dict]:
        backend = items[0][0]
        threads = getattr(backend, "intra_op_threads", None)
        if getattr(backend, "row_threads", 1) > 1:  # it rolls the batch out in parts on its own threads
            threads = None
        if alone and threads is not None and batcher.queued == 0 and frames(items) >= settings.world_model_alone_min_frames:
            with threads(alone):
                return _roll_out_together(items)
        return _roll_out_together(items)

    wait_ms = default_max_wait_ms(settings.world_model_max_wait_ms, settings.torch_device)
    batcher = Batcher(run, max_size=settings.world_model_max_batch, max_wait_ms=wait_ms,
                      size=lambda item: len(item[2]), key=_batch_key, name="rollout")
    return batcher


class WorldModelServing:
    def __init__(self, backend: WorldModelBackend, spec: TaskSpec | None = None, max_frames: int | None = None,
                 batcher: Batcher[RolloutItem, dict] | None = None):
        """batcher: shares the backend with concurrent requests (rollout_batcher); None: calls it directly."""
        self.backend = backend
        self.spec = spec or spec_of(get_settings())
        self.max_frames = get_settings().max_rollout_frames if max_frames is None else max_frames
        self.batcher = batcher

    def _roll_out(self, observations: np.ndarray, plans: np.ndarray, proprio: np.ndarray | None,
                  substeps_from: np.ndarray | None = None) -> dict:
        item = (self.backend, observations, plans, proprio, substeps_from)
        if self.batcher is None:
            return _roll_out_together([item])[0]
        try:
            return self.batcher.submit(item)
        except deadlines.DeadlinePassed as exc:  # dropped from its batch: nobody waits for the answer any more
            raise HTTPException(status_code=503, detail=str(exc)) from None

    def rollout(self, request: RolloutRequest) -> RolloutResponse:
        check_batch(request.plans, "plans", 2, self.max_frames, "plan steps (K x T)")
        observations = expect_shape(
            request.observations.to_numpy("observations"), "observations", (None, *self.spec.image_shape, 3), "uint8"
        )
        if not 1 <= len(observations) <= self.backend.max_history:
            raise BadInput("observations", f"need 1..{self.backend.max_history} frames, got {len(observations)}")
        plans = check_plans(request.plans.to_numpy("plans"), self.spec)
        whole = None
        if request.rows is not None:
            lo, hi = request.rows
            if not 0 <= lo < hi <= len(plans):
                raise BadInput("rows", f"need 0 <= start < stop <= {len(plans)} (the plans), got [{lo}, {hi}]")
            whole, plans = plans, plans[lo:hi]
        proprio = None
        if request.proprio is not None:
            proprio = np.asarray(request.proprio, np.float32)
            if proprio.shape != (self.spec.proprio.dim,):
                raise BadInput("proprio", f"needs {self.spec.proprio.dim} values ({', '.join(self.spec.proprio.names)}), "
                               f"got {proprio.size}")
            if not np.isfinite(proprio).all():
                raise BadInput("proprio", "must be finite numbers")
        out = self._roll_out(observations, plans, proprio, whole)
        latents = obs_latent = None
        if request.return_latents:
            latents, obs_latent = encode_array(out["latents"].astype(np.float32)), encode_array(out["obs_latent"].astype(np.float32))
        trust = None
        if request.return_trust:  # the region lives beside the checkpoint (reoi train trust-region)
            folder = getattr(self.backend, "checkpoint", None) or get_settings().world_model_checkpoint
            trust = trust_results(folder, out["obs_latent"], plans)
        novelty = None
        if request.return_novelty:  # the bank lives beside the checkpoint (reoi train novelty-bank --out ...)
            folder = getattr(self.backend, "checkpoint", None) or get_settings().world_model_checkpoint
            ratio = novelty_map(self.backend, folder, observations[-1])
            novelty = None if ratio is None else encode_array(ratio)
        return RolloutResponse(frames=encode_array(out["frames"]), latents=latents, obs_latent=obs_latent, trust=trust,
                               novelty=novelty, model=self.backend.model or self.backend.name)
