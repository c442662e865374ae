"""Steps 5-7 of a request, pipelined: roll the K plans out in chunks, and segment | depth | composite chunk i
while chunk i+1 is rolled out, so the world model's core and the others' are busy at the same time.

    bounds = plan_chunks(k, t, settings.gateway_plan_chunk)   # [(0, 8), (8, 16), ...] or [(0, k)]: not chunked
    predicted = await pipelined(stages, run, settings, start, plans, proprio, bounds, layers, trust)

Each chunk's rollout request carries all K plans and `rows=[lo, hi]` (shared.contracts.RolloutRequest): the world
model counts the sub-steps over the whole request, as it does unchunked. Chunks are never smaller than the batch
sizes from which the stages' rows come out bit for bit the same in any batch (shared.batching.ROW_STABLE_PLANS
plans, ROW_STABLE_IMAGES frames), so the frames, id maps, depth, composited frames and hence the verdicts equal
the unchunked path's (tests/gateway/test_pipeline.py compares them). The rollouts run one after another (issued
together, the world model's batcher would merge them back into one batch); a chunk's segment, depth and
composite run as a task beside the next rollout. Any failure cancels what is still running and re-raises.

Shapes: start H,W,3 uint8; plans K,T,A float32; a chunk is rows lo..hi-1 (n = hi - lo plans).
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import Any, Awaitable

import numpy as np

from gateway import checks
from gateway.compositing import DistractorLayer, composite
from shared.batching import ROW_STABLE_IMAGES, ROW_STABLE_PLANS, even_parts
from shared.contracts import DepthRequest, Instance, RolloutRequest, SegmentRequest, TrustResult
from shared.tensors import encode_array


def plan_chunks(plans: int, steps: int, chunk: int) -> list[tuple[int, int]]:
    """[lo, hi) row ranges of `plans` plans in chunks of at least `chunk` plans (as even as they go), never fewer
    than ROW_STABLE_PLANS plans or ROW_STABLE_IMAGES frames a chunk; [(0, plans)] when that leaves one chunk
    (or chunk is 0: off)."""
    if chunk <= 0:
        return [(0, plans)]
    size = max(chunk, ROW_STABLE_PLANS, math.ceil(ROW_STABLE_IMAGES / max(steps, 1)))
    count = plans // size
    if count < 2:
        return [(0, plans)]
    return even_parts(plans, count)


@dataclass
class Imagination:
    """What steps 5-7 made of the K plans (T steps each); gateway.imagine adds the layers and obstacles."""

    frames: np.ndarray                   # K,T,H,W,3 uint8: what the verifier judges (composited if layers)
    id_maps: np.ndarray                  # K,T,H,W int32: segmentation of the predicted frames (pre-composite)
    instances: list[list[list[Instance]]]  # K x T lists of the instances in id_maps
    depth: np.ndarray                    # K,T,H,W float32: depth of the predicted frames (pre-composite)
    layers: list[DistractorLayer]        # the reinserted distractors ([] in direct mode or without any)
    obstacles: list[DistractorLayer] = field(default_factory=list)  # observed objects judged as static colliders, not composited
    inpainted: np.ndarray | None = None  # H,W,3 uint8: the observation the plans were rolled out from, if changed
    trust: list[TrustResult] | None = None  # per plan, mode trust_region only


async def gather_or_cancel(*awaitables: Awaitable[Any]) -> list[Any]:
    """asyncio.gather that cancels the other calls as soon as one fails, then re-raises."""
    tasks = [asyncio.ensure_future(a) for a in awaitables]
    try:
        return list(await asyncio.gather(*tasks))
    except BaseException:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        raise


def rollout_frames(answer, n: int, t: int, h: int, w: int, trust: bool, min_std: float) -> np.ndarray:
    """A RolloutResponse of n plans -> its frames n,T,H,W,3 uint8, checked (and its trust results, if asked)."""
    frames = checks.decode("world_model", answer.frames, "frames", (n, t, h, w, 3), "uint8")
    frames = checks.frame_statistics("world_model", frames, "frames", min_std)
    if trust and (answer.trust is None or len(answer.trust) != n):
        raise checks.inconsistent("world_model", f"trust has {len(answer.trust or [])} results for {n} plans")
    return frames


def checked_layers(segmented, depth, n: int, t: int, h: int, w: int, settings) -> tuple[np.ndarray, list, np.ndarray]:
    """The segment and depth answers of n*T frames -> (id_maps n,T,H,W int32, n x T instance lists, depth n,T,H,W),
    checked against the request."""
    id_maps = checks.decode_ids("segmentation", segmented.id_maps, "id_maps", (n * t, h, w))
    checks.instance_lists("segmentation", segmented.instances, n * t, id_maps)
    depths = checks.decode("depth", depth.depth, "depth", (n * t, h, w), "float32")
    depths = checks.depth_range("depth", depths, settings.depth_min_m, settings.depth_max_m)
    instances = [segmented.instances[i * t:(i + 1) * t] for i in range(n)]
    return id_maps.reshape(n, t, h, w), instances, depths.reshape(n, t, h, w)


async def pipelined(stages, run, settings, start: np.ndarray, plans: np.ndarray, proprio, bounds: list[tuple[int, int]],
                    layers: list[DistractorLayer], trust: bool) -> Imagination:
    """Roll out each chunk of `bounds` in turn (one chunk [(0, K)]: one batch, no `rows`); each chunk's segment |
    depth | composite runs beside the next rollout. Every check and copy of the arrays runs in a worker thread, off
    the event loop; chunks are written into K-sized arrays as they come. run.timings_ms gets each stage's summed
    wall time and, when chunked, `predict`: the wall time of the whole."""
    k, t = plans.shape[:2]
    h, w = start.shape[:2]
    chunked = len(bounds) > 1
    observations, all_plans = encode_array(start[None]), encode_array(plans)
    began = time.perf_counter()
    if chunked:
        out = Imagination(np.empty((k, t, h, w, 3), np.uint8), np.empty((k, t, h, w), np.int32), [[] for _ in range(k)],
                          np.empty((k, t, h, w), np.float32), layers=[])

    async def finish(lo: int, hi: int, frames: np.ndarray) -> Imagination:
        n = hi - lo
        flat = encode_array(frames.reshape(n * t, h, w, 3))
        segmented, depth = await gather_or_cancel(
            run.timed("segment_frames", stages.segment(SegmentRequest(images=flat)), add=True),
            run.timed("depth_frames", stages.depth(DepthRequest(images=flat)), add=True),
        )
        id_maps, instances, depths = await asyncio.to_thread(checked_layers, segmented, depth, n, t, h, w, settings)
        if layers:
            frames = await run.timed("composite", asyncio.to_thread(composite, frames, depths, layers), add=True)
        if not chunked:
            return Imagination(frames, id_maps, instances, depths, layers=[])

        def place() -> None:
            out.frames[lo:hi], out.id_maps[lo:hi], out.depth[lo:hi] = frames, id_maps, depths
            out.instances[lo:hi] = instances
        await asyncio.to_thread(place)
        return out

    tasks: list[asyncio.Future] = []
    trusts: list[TrustResult] = []
    try:
        for lo, hi in bounds:
            for task in tasks:   # a chunk that already failed ends the request now, naming its own stage
                if task.done() and not task.cancelled() and task.exception() is not None:
                    raise task.exception()
            answer = await run.timed("rollout_plans", stages.rollout(RolloutRequest(
                observations=observations, proprio=proprio, plans=all_plans, rows=[lo, hi] if chunked else None,
                return_trust=trust)), add=True)
            frames = await asyncio.to_thread(rollout_frames, answer, hi - lo, t, h, w, trust, settings.min_frame_std)
            trusts += answer.trust if trust else []
            tasks.append(asyncio.ensure_future(finish(lo, hi, frames)))
        predicted = (await asyncio.gather(*tasks))[-1]
    except BaseException:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        raise
    predicted.trust = trusts if trust else None
    if chunked:
        run.timings_ms["predict"] = round((time.perf_counter() - began) * 1e3, 3)
    return predicted
