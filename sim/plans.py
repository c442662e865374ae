"""Candidate pick-and-place plans (the stand-in for the paper's Diffusion Policy).

A plan is built from keypoints (above pepper, grasp, close, lift, via, above pan, open, retreat)
that depend on a mode (transit height, detour route, failure kind), then expanded to `horizon`
steps. The sampler knows the task layout only, never the distractors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.constants import ACTION_HIGH, ACTION_LOW
from sim.exploration import explore_trajectory
from sim.scene import TaskLayout

CLOSE, OPEN = 1.0, 0.0
HIGH_TRANSIT = (0.30, 0.40)       # z of a high transit (clears every distractor we ship)
LOW_TRANSIT = (0.08, 0.11)        # z of a low transit (through whatever stands in the corridor)
APPROACH_Z = (0.16, 0.24)
RELEASE_Z = (0.19, 0.26)
RETREAT_Z = (0.32, 0.40)
DETOUR_Y = 0.30                   # |y| of a front/back detour waypoint
MISS_OFFSET = (0.065, 0.10)       # grasp offset of a missed grasp
LIFT_TOWARD_VIA = 0.3             # the lift already moves this fraction toward the via point


@dataclass(frozen=True)
class PlanMode:
    name: str
    transit: str = "high"         # high | low
    route: str = "direct"         # direct | front | back | arc
    miss: bool = False            # grasp offset: the pepper is never picked up
    drop_early: bool = False      # opens at the via point instead of above the pan
    retry: bool = False           # misses once, then grasps


PLAN_MODES: tuple[PlanMode, ...] = (
    PlanMode("direct_high"), PlanMode("front_high", route="front"), PlanMode("back_high", route="back"),
    PlanMode("direct_low", transit="low"), PlanMode("front_low", "low", "front"), PlanMode("back_low", "low", "back"),
    PlanMode("miss_grasp", miss=True), PlanMode("drop_early", drop_early=True),
)
DEMO_MODES: tuple[PlanMode, ...] = PLAN_MODES + (
    PlanMode("arc_high", route="arc"), PlanMode("retry_grasp", retry=True), PlanMode("retry_low", "low", retry=True),
    PlanMode("drop_early_low", "low", drop_early=True),
)
MODE_BY_NAME = {m.name: m for m in DEMO_MODES}


def modes_by_name(names: list[str]) -> tuple[PlanMode, ...]:
    """Demo mode names -> their PlanModes; ValueError naming any unknown one (or an empty list)."""
    unknown = sorted(set(names) - set(MODE_BY_NAME))
    if unknown or not names:
        raise ValueError(f"unknown demo modes {unknown}; known: {', '.join(MODE_BY_NAME)}" if unknown else "no demo modes given")
    return tuple(MODE_BY_NAME[n] for n in names)


def _u(rng, lo_hi) -> float:
    return float(rng.uniform(*lo_hi))


def mode_keypoints(layout: TaskLayout, mode: PlanMode, rng: np.random.Generator, noise: float) -> np.ndarray:
    """-> keypoints: P,4 (x, y, z, g) for one plan of `mode`, jittered by `noise` metres."""
    px, py, pz = layout.pepper
    cx, cy = layout.pan.center
    j = lambda: rng.normal(0.0, noise, 2)  # noqa: E731
    zt = _u(rng, HIGH_TRANSIT if mode.transit == "high" else LOW_TRANSIT)
    kps: list[tuple[float, float, float, float]] = [(px + j()[0], py + j()[1], _u(rng, APPROACH_Z), OPEN)]

    def grasp(offset: bool) -> None:
        gx, gy = np.array([px, py]) + j() * 0.4
        if offset:
            ang = rng.uniform(0, 2 * np.pi)
            gx, gy = np.array([gx, gy]) + _u(rng, MISS_OFFSET) * np.array([np.cos(ang), np.sin(ang)])
        gz = pz + rng.uniform(-0.004, 0.01)
        kps.extend([(gx, gy, gz, OPEN), (gx, gy, gz, CLOSE)])

    if mode.retry:
        grasp(True)
        kps.append((px + j()[0], py + j()[1], _u(rng, APPROACH_Z) - 0.04, OPEN))
    grasp(mode.miss)
    mx = (px + cx) / 2 + j()[0]
    if mode.route == "direct":
        vias = [(mx, (py + cy) / 2 + j()[1], zt)]
    elif mode.route == "arc":
        vias = [(px + (cx - px) * 0.33, py + j()[1], zt + 0.06), (px + (cx - px) * 0.66, cy + j()[1], zt + 0.06)]
    else:
        side = -1.0 if mode.route == "front" else 1.0
        vias = [(mx, side * DETOUR_Y + j()[1], zt)]
    vx, vy, _ = vias[0]
    kps.append((px + (vx - px) * LIFT_TOWARD_VIA, py + (vy - py) * LIFT_TOWARD_VIA, zt, CLOSE))
    for k, (x, y, z) in enumerate(vias):
        g = OPEN if (mode.drop_early and k == len(vias) - 1) else CLOSE
        kps.append((x, y, z, g))
    rz = _u(rng, RELEASE_Z)
    ax, ay = np.array([cx, cy]) + j() * 0.6
    carry = OPEN if mode.drop_early else CLOSE
    kps.extend([(ax, ay, rz, carry), (ax, ay, rz, OPEN)])
    kps.append((ax + j()[0] * 2, ay + j()[1] * 2, _u(rng, RETREAT_Z), OPEN))
    return np.asarray(kps, dtype=np.float64)


def expand_keypoints(keypoints: np.ndarray, horizon: int, rng: np.random.Generator,
                     start: np.ndarray | None = None, hover_fraction: float = 0.25) -> np.ndarray:
    """keypoints: P,4 -> actions: horizon,4. Long moves are split into interpolated sub-steps;
    what is left over is spent hovering at the end. horizon < P truncates."""
    n = len(keypoints)
    if horizon <= n:
        return keypoints[:horizon].copy()
    prev = np.vstack([keypoints[:1] if start is None else np.r_[start[:3], keypoints[0, 3]][None], keypoints[:-1]])
    lengths = np.linalg.norm(keypoints[:, :3] - prev[:, :3], axis=1) + 1e-3
    extra = horizon - n
    spend = extra - int(rng.integers(0, int(extra * hover_fraction) + 1))
    steps = np.ones(n, dtype=int)
    if spend > 0:
        steps += rng.multinomial(spend, lengths / lengths.sum())
    actions = []
    for a, b, s in zip(prev, keypoints, steps):
        for k in range(1, s + 1):
            actions.append(np.r_[a[:3] + (b[:3] - a[:3]) * (k / s), b[3]])
    actions += [actions[-1]] * (horizon - len(actions))
    return np.asarray(actions)


def _clip(plans: np.ndarray) -> np.ndarray:
    return np.clip(plans, ACTION_LOW, ACTION_HIGH).astype(np.float32)


def sample_plans(layout: TaskLayout, k: int, rng: np.random.Generator, horizon: int = 8,
                 start: np.ndarray | None = None, noise: float = 0.012,
                 modes: tuple[PlanMode, ...] = PLAN_MODES) -> tuple[np.ndarray, list[str]]:
    """-> plans: K,T,4 float32 and the mode name of each plan.

    Modes cycle through a random permutation of `modes`, so K >= len(modes) covers every mode:
    safe successes (high transit), corridor-crossing low transits, misses and early drops."""
    order: list[PlanMode] = []
    while len(order) < k:
        order += [modes[i] for i in rng.permutation(len(modes))]
    order = order[:k]
    plans = [expand_keypoints(mode_keypoints(layout, m, rng, noise), horizon, rng, start) for m in order]
    return _clip(np.stack(plans)), [m.name for m in order]


PLAN_PACED_EXTRA_STEPS = (0, 4)   # a plan-paced demo takes its keypoint count plus this many sub-steps


def sample_demo(layout: TaskLayout, rng: np.random.Generator, start: np.ndarray, horizon: int = 24,
                noise: float = 0.02, plan_paced: bool = False,
                modes: tuple[PlanMode, ...] = DEMO_MODES) -> tuple[np.ndarray, str]:
    """A scripted demonstration: actions: horizon,4 float32 of a random demo mode, and its name.

    By default the pick-and-place is spread over all `horizon` steps (slow, interpolated moves). A
    `plan_paced` demo moves at the pace of the gateway's candidate plans (sample_plans(horizon=8): about
    one keypoint per step, plus 0-4 sub-steps) and spends the rest of the episode exploring from where it
    ended (sim.exploration): the world model has to see carries at the pace it is asked to predict."""
    mode = modes[int(rng.integers(len(modes)))]
    kps = mode_keypoints(layout, mode, rng, noise)
    if plan_paced:
        lead, task_steps = 0, min(horizon, len(kps) + int(rng.integers(PLAN_PACED_EXTRA_STEPS[0], PLAN_PACED_EXTRA_STEPS[1] + 1)))
    else:
        lead, task_steps = int(rng.integers(0, 2)), horizon     # sometimes hover once first
    hover = np.repeat(np.r_[start[:3], OPEN][None], lead, axis=0)
    task = expand_keypoints(kps, task_steps - lead, rng, start)
    rest = horizon - task_steps
    tail = explore_trajectory(layout, rng, task[-1], steps=rest) if rest else np.zeros((0, 4))
    return _clip(np.vstack([hover, task, tail])), mode.name
