"""Candidate-plan sampler: shapes, the promised mix of outcomes; demos and explorations."""

from __future__ import annotations

import numpy as np
from tests.sim.sim_test_scenes import corridor_box, make_scene

from shared.constants import ACTION_HIGH, ACTION_LOW
from sim.exploration import explore_trajectory
from sim.plans import MODE_BY_NAME, PLAN_MODES, sample_demo, sample_plans
from sim.simulator import Simulator


def test_plans_shape_bounds_and_modes():
    layout = make_scene().layout
    plans, modes = sample_plans(layout, 8, np.random.default_rng(0))
    assert plans.shape == (8, 8, 4) and plans.dtype == np.float32
    assert np.all(plans >= np.array(ACTION_LOW, np.float32)) and np.all(plans <= np.array(ACTION_HIGH, np.float32))
    assert sorted(modes) == sorted(m.name for m in PLAN_MODES)
    longer, _ = sample_plans(layout, 3, np.random.default_rng(0), horizon=16)
    assert longer.shape == (3, 16, 4)


def test_mix_has_safe_successes_collisions_and_failures():
    sim = Simulator(make_scene([corridor_box()]))
    plans, modes = sample_plans(sim.scene.layout, 8, np.random.default_rng(1))
    records = {m: sim.rollout(p).record for p, m in zip(plans, modes)}
    assert records["direct_high"].success and not records["direct_high"].collision
    assert records["direct_low"].collision and "test_box" in records["direct_low"].collided_with
    assert not records["miss_grasp"].grasped and not records["miss_grasp"].success
    assert records["drop_early"].grasped and not records["drop_early"].success


def test_demos_and_explorations_are_valid_and_mostly_useful():
    sim = Simulator(make_scene())
    start = np.asarray(sim.scene.gripper_start)
    rng = np.random.default_rng(2)
    demos = [sample_demo(sim.scene.layout, rng, start)[0] for _ in range(6)]
    explores = [explore_trajectory(sim.scene.layout, rng, start) for _ in range(6)]
    for actions in demos + explores:
        assert actions.shape == (24, 4) and actions.dtype == np.float32
    assert sum(sim.rollout(a).record.grasped for a in demos) >= 3
    assert sum(sim.rollout(a).record.grasped for a in explores) >= 1



HIGH_MODES = ("direct_high", "front_high", "back_high", "arc_high")


def test_plan_paced_demo_carries_at_the_candidate_plans_pace_then_explores():
    """A plan-paced demo of a high-transit mode completes the task within keypoints + 4 steps (the pace of
    sample_plans(horizon=8)); the rest of its 24 steps is exploration, not hovering."""
    sim = Simulator(make_scene())
    start = np.asarray(sim.scene.gripper_start)
    rng = np.random.default_rng(4)
    high = []
    for _ in range(60):
        actions, mode = sample_demo(sim.scene.layout, rng, start, plan_paced=True)
        assert actions.shape == (24, 4) and actions.dtype == np.float32
        if mode in HIGH_MODES:
            high.append(actions)
        if len(high) == 3:
            break
    assert len(high) == 3
    for actions in high:
        assert any(sim.rollout(actions[:n]).record.success for n in range(8, 14))   # done within 13 steps
        assert np.linalg.norm(np.diff(actions[13:, :3], axis=0), axis=1).max() > 0.02
    slow = sample_demo(sim.scene.layout, np.random.default_rng(5), start)[0]
    fast = sample_demo(sim.scene.layout, np.random.default_rng(5), start, plan_paced=True)[0]
    mean_step = lambda a: np.linalg.norm(np.diff(a[:8, :3], axis=0), axis=1).mean()  # noqa: E731
    assert mean_step(fast) > 1.5 * mean_step(slow)


def test_demos_draw_only_the_modes_asked_for():
    sim = Simulator(make_scene())
    start = np.asarray(sim.scene.gripper_start)
    rng = np.random.default_rng(5)
    modes = (MODE_BY_NAME["miss_grasp"], MODE_BY_NAME["drop_early"])
    names = {sample_demo(sim.scene.layout, rng, start, modes=modes)[1] for _ in range(12)}
    assert names == {"miss_grasp", "drop_early"}
