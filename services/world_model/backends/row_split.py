"""Rolling one batch's plans out in parts, side by side on the CPU's cores, with the frames of the whole batch.

A rollout batch on one intra-op thread leaves the other cores idle while the gateway waits on it (a lone robot's
K=8, T=8 rollout is the longest stage of its request), and torch's second intra-op thread buys little on these
small GEMMs (600 against 437 ms of CPU for the same wall time, docs/performance.md). Rows, though, are
independent: the plans of a batch cut into contiguous parts, each rolled out by its own thread at one intra-op
thread, cost about the CPU of the whole batch (+2-4 %) in about 1 / parts of its wall time.

    parts = row_parts([8], steps=8, threads=2)        # [(0, 4), (4, 8)]
    pieces = part_requests(requests, count_from, lo, hi)  # the requests' rows in [lo, hi), with their sub-step plans

The parts' rows equal the whole batch's bit for bit only where the kernels do not change with the batch size:
on the CPUs measured here, parts of 2 or more plans give the 8-plan batch's frames and latents, a part of 1 plan
does not (the predictor's GEMMs and the decoder's passes under 16 frames round differently). So a part has at
least MIN_PLANS plans and MIN_FRAMES frames (plans x steps), several requests are cut only between requests, and
the backend checks on load that its parts answer as the whole batch (`EmbeddedWorldModel.row_split_ok`) before it
splits anything.
"""

from __future__ import annotations

import math

import numpy as np

from shared.batching import even_parts

MIN_PLANS = 4    # plans in a part (parts of 2 already matched the 8-plan batch on the CPUs measured; 1 did not)
MIN_FRAMES = 16  # plans x steps in a part: the decoder's passes are bit for bit stable from 16 frames


def row_parts(sizes: list[int], steps: int, threads: int) -> list[tuple[int, int]]:
    """[lo, hi) row ranges of a batch of requests with `sizes` plans (T = `steps` each) for up to `threads` threads:
    one request is cut into parts as even as they go, of at least MIN_PLANS plans and MIN_FRAMES frames; several
    requests only between requests, each part near an equal share of the plans. [(0, B)]: not split."""
    total = sum(sizes)
    if threads < 2 or total == 0:
        return [(0, total)]
    if len(sizes) == 1:
        least = max(MIN_PLANS, math.ceil(MIN_FRAMES / max(steps, 1)))
        count = min(threads, total // least)
        return even_parts(total, count) if count >= 2 else [(0, total)]
    ends = np.cumsum(sizes)  # request boundaries; a cut goes where the running count is nearest each share
    cuts = sorted({int(ends[np.argmin(np.abs(ends[:-1] - total * n / threads))]) for n in range(1, threads)})
    edges = [0, *cuts, total]
    return [(lo, hi) for lo, hi in zip(edges[:-1], edges[1:]) if hi > lo]


def part_requests(requests: list[tuple], count_from: list, lo: int, hi: int) -> tuple[list[tuple], list]:
    """The requests' (observations, plans, proprio) rows in [lo, hi) of their concatenation, and for each piece the
    plans its sub-steps are counted over: the request's own `count_from` entry if it has one, else all its plans
    when the piece is only some of them (None when it is the whole request, as unsplit)."""
    pieces, counts, start = [], [], 0
    for (observations, plans, proprio), whole in zip(requests, count_from):
        a, b = max(lo, start), min(hi, start + len(plans))
        if a < b:
            rows = plans[a - start:b - start]
            pieces.append((observations, rows, proprio))
            counts.append(whole if whole is not None or len(rows) == len(plans) else plans)
        start += len(plans)
    return pieces, counts
