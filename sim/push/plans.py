"""Pusher plans: scripted pushes (training demos and the bench's candidates), random exploration.

A push goes from the pusher's start, around the block when the block is in the way, to a pre-push point
behind the block (seen from the aim point), then sweeps the block toward the aim point and stops.
`sample_plans` mixes plans so selection matters: aimed pushes (mostly good), misses (aimed beside the
zone, or stopping short), pushes routed over a distractor or sweeping the block into one, and wanders.
Shapes: a plan is T,2 float32 waypoints (metres, table frame).
"""

from __future__ import annotations

import numpy as np

from sim.push import scene as S

CONTACT_M = S.BLOCK_HALF + S.PUSHER_RADIUS    # pusher centre to block centre when pushing a side's middle
CLEAR_M = S.BLOCK_HALF * 1.45 + S.PUSHER_RADIUS + 0.01   # passing the block farther than this never touches it
PRE_M = S.BLOCK_HALF * 1.42 + S.PUSHER_RADIUS + 0.006    # pre-push point behind the block: clear of a turned corner


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(*v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0, 1))
    return float(np.hypot(*(a + t * ab - p)))


def push_path(start, block, aim, overshoot: float = 0.0, side_bias: float = 0.0) -> list[np.ndarray]:
    """Polyline (list of 2-vectors) of a push that brings the block's centre to `aim` (+ overshoot m)."""
    start, b, aim = np.asarray(start, float), np.asarray(block[:2], float), np.asarray(aim, float)
    u = _unit(aim - b)
    pre = b - u * PRE_M
    pts = [start]
    if _seg_dist(b, start, pre) < min(CLEAR_M, PRE_M - 0.003):   # the block is in the way: around it, start's side
        perp = np.array([-u[1], u[0]])
        side = np.sign(np.dot(start - b, perp)) or 1.0
        if side_bias:
            side = np.sign(side_bias)
        around = b + perp * side * (CLEAR_M + 0.01)
        if _seg_dist(b, start, around) < CLEAR_M:
            pts.append(b + perp * side * (CLEAR_M + 0.01) + u * (CLEAR_M + 0.01))
        pts.append(around)
        pts.append(around - u * (CLEAR_M * 0.8))
    pts.append(pre)
    end = aim - u * (CONTACT_M - 0.004) + u * overshoot
    pts.append(end)
    return pts


def pace_path(points: list[np.ndarray], steps: int, pace: float) -> np.ndarray:
    """Waypoints every `pace` metres along the polyline (corners kept), held at the end -> steps,2."""
    out, cur = [], points[0]
    for nxt in points[1:]:
        seg = nxt - cur
        n = max(1, int(np.ceil(np.hypot(*seg) / pace - 1e-6)))
        out += [cur + seg * (j / n) for j in range(1, n + 1)]
        cur = nxt
    out = out[:steps] + [out[-1] if out else cur] * max(0, steps - len(out))
    return np.clip(np.asarray(out, np.float32), -S.REACH, S.REACH)


def explore(start, rng: np.random.Generator, steps: int, block=None) -> np.ndarray:
    """Random waypoints: mostly moves of up to MAX_STEP_M in a wandering direction, some toward the block,
    some holds and some beyond the step cap (the pusher stops at the cap)."""
    out, cur = [], np.asarray(start, float)
    heading = rng.uniform(0, 2 * np.pi)
    for _ in range(steps):
        r = rng.random()
        if r < 0.1:
            nxt = cur.copy()
        elif block is not None and r < 0.35:
            nxt = cur + _unit(np.asarray(block[:2]) - cur + rng.normal(0, 0.03, 2)) * rng.uniform(0.03, S.MAX_STEP_M)
        else:
            heading += rng.normal(0, 0.8)
            length = rng.uniform(0.02, S.MAX_STEP_M * (1.5 if rng.random() < 0.1 else 1.0))
            nxt = cur + length * np.array([np.cos(heading), np.sin(heading)])
        nxt = np.clip(nxt, -S.REACH, S.REACH)
        if np.any(np.abs(nxt) >= S.REACH):
            heading += np.pi / 2
        out.append(nxt)
        cur = nxt if np.hypot(*(nxt - cur)) <= S.MAX_STEP_M else cur + _unit(nxt - cur) * S.MAX_STEP_M
    return np.asarray(out, np.float32)


def demo(scene: S.PushScene, rng: np.random.Generator, steps: int) -> np.ndarray:
    """A training demo (no distractors in training scenes): a push toward the goal zone or a random point."""
    aim = np.asarray(scene.goal) + rng.normal(0, 0.03, 2) if rng.random() < 0.7 else rng.uniform(-0.2, 0.2, 2)
    pts = push_path(scene.pusher, scene.block, aim, overshoot=rng.uniform(-0.02, 0.03))
    plan = pace_path(pts, steps, rng.uniform(0.05, S.MAX_STEP_M))
    tail = np.flatnonzero(np.all(plan == plan[-1], axis=1))
    if len(tail) > 2 and rng.random() < 0.6:  # after the push: wander off (retreat and explore)
        first = int(tail[1])
        plan[first:] = explore(plan[first - 1], rng, steps - first, scene.block)
    return plan


MODES = ("push", "push_wide", "miss", "short", "through", "sweep_into", "wander")


def _through_distractor(scene: S.PushScene, start, rng) -> list[np.ndarray]:
    d = scene.distractors[int(rng.integers(len(scene.distractors)))]
    return [np.asarray(start, float), np.asarray(d.center, float) + rng.normal(0, 0.005, 2)]


def plan_of_mode(mode: str, scene: S.PushScene, rng: np.random.Generator, steps: int) -> np.ndarray:
    start, goal = np.asarray(scene.pusher), np.asarray(scene.goal)
    pace = S.MAX_STEP_M * rng.uniform(0.85, 1.0)
    if mode in ("through", "sweep_into") and not scene.distractors:
        mode = "miss"
    if mode == "push":
        pts = push_path(start, scene.block, goal + rng.normal(0, 0.01, 2), overshoot=rng.uniform(-0.01, 0.02))
    elif mode == "push_wide":   # around the block on the other side
        pts = push_path(start, scene.block, goal + rng.normal(0, 0.015, 2), side_bias=rng.choice([-1.0, 1.0]))
    elif mode == "miss":        # aimed well beside the zone
        off = _unit(rng.normal(0, 1, 2)) * rng.uniform(S.GOAL_HALF + 0.06, S.GOAL_HALF + 0.12)
        pts = push_path(start, scene.block, goal + off)
    elif mode == "short":       # stops well before the zone
        b = np.asarray(scene.block[:2])
        pts = push_path(start, scene.block, b + (goal - b) * rng.uniform(0.0, 0.3))
    elif mode == "through":     # drives over a distractor on the way
        pts = _through_distractor(scene, start, rng)
        pts += push_path(pts[-1], scene.block, goal)[1:]
    elif mode == "sweep_into":  # pushes the block into a distractor
        d = scene.distractors[int(rng.integers(len(scene.distractors)))]
        pts = push_path(start, scene.block, np.asarray(d.center))
    else:
        return explore(start, rng, steps, scene.block)
    return pace_path(pts, steps, pace)


def sample_plans(scene: S.PushScene, k: int, rng: np.random.Generator, steps: int = 8) -> tuple[np.ndarray, list[str]]:
    """K plans of `steps` waypoints: a mix of MODES (the first three always push, miss, through) -> (K,T,2, modes)."""
    base = ["push", "miss", "through", "push_wide", "sweep_into", "short", "push", "wander"]
    modes = (base * (k // len(base) + 1))[:k]
    modes = [modes[i] for i in rng.permutation(k)]
    return np.stack([plan_of_mode(m, scene, rng, steps) for m in modes]).astype(np.float32), modes
