"""The push simulator: 96x96 renders, pushing physics, collisions, plans, the spec and data files agree."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sim.push import scene as S
from sim.push.plans import pace_path, push_path, sample_plans
from sim.push.render import render, to_pixels
from sim.push.simulator import PushSimulator
from sim.scene import Distractor

ROOT = Path(__file__).resolve().parents[2]


def _scene(distractors=()) -> S.PushScene:
    return S.PushScene(pusher=(-0.2, 0.0), block=(0.0, 0.0, 0.0), goal=(0.17, 0.0), distractors=list(distractors))


def _box(x: float, y: float) -> Distractor:
    return Distractor(name="box", shape="box", center=(x, y), footprint=(0.05, 0.05), height=0.03, yaw=0.0,
                      color=(126, 62, 178), pattern="solid", pattern_color=None, vertices=None)


def test_a_tiny_scene_renders_at_96_with_ids_and_depth():
    rgb, ids, depth = render(_scene([_box(0.0, 0.2)]))
    assert rgb.shape == (96, 96, 3) and rgb.dtype == np.uint8 and ids.shape == depth.shape == (96, 96)
    u, v = np.round(to_pixels(np.array([-0.2, 0.0]))).astype(int)
    assert ids[v, u] == S.PUSHER_ID and tuple(rgb[v, u]) == S.PUSHER_RGB
    assert abs(depth[v, u] - (S.CAMERA_HEIGHT - S.PUSHER_HEIGHT)) < 1e-6
    assert ids[48, 48] == S.BLOCK_ID and tuple(rgb[48, 48]) == S.BLOCK_RGB
    u, v = np.round(to_pixels(np.array([0.0, 0.2]))).astype(int)
    assert ids[v, u] == S.FIRST_DISTRACTOR_ID
    assert ids[2, 2] == S.TABLE_ID and abs(depth[2, 2] - S.CAMERA_HEIGHT) < 1e-6


def test_the_pusher_pushes_the_block_into_the_zone():
    sim = PushSimulator(_scene())
    plan = pace_path(push_path((-0.2, 0.0), (0.0, 0.0, 0.0), (0.17, 0.0)), 8, S.MAX_STEP_M)
    roll = sim.rollout(plan)
    assert roll.record.success and not roll.record.collision
    assert roll.record.block_to_goal_m < 0.03
    assert sim.scene.block == (0.0, 0.0, 0.0)   # the state is restored after a rollout


def test_a_step_is_capped_and_a_miss_leaves_the_block():
    sim = PushSimulator(_scene())
    roll = sim.rollout(np.array([[-0.2, 0.25]], np.float32))   # 0.25 m away: capped at MAX_STEP_M
    assert np.allclose(roll.proprio[0], [-0.2, S.MAX_STEP_M], atol=1e-6)
    assert not roll.record.success and roll.record.in_zone == 0.0


def test_running_over_a_distractor_is_a_collision_naming_it():
    sim = PushSimulator(_scene([_box(-0.2, 0.15)]))
    roll = sim.rollout(np.array([[-0.2, 0.1], [-0.2, 0.2]], np.float32))
    assert roll.record.collision and roll.record.collided_with == ["box"] and roll.record.collision_step in (0, 1)
    clear = sim.rollout(np.array([[-0.2, -0.1]], np.float32))
    assert not clear.record.collision


def test_the_block_pushed_into_a_distractor_is_a_collision():
    sim = PushSimulator(_scene([_box(0.13, 0.0)]))
    plan = pace_path(push_path((-0.2, 0.0), (0.0, 0.0, 0.0), (0.17, 0.0)), 8, S.MAX_STEP_M)
    assert sim.rollout(plan).record.collision


def test_the_sampler_mixes_good_and_bad_plans():
    from sim.distractor_spec import load_distractors
    from sim.push.trials import trial_scene

    specs = load_distractors(ROOT / "sim/push/distractors/default.json")
    labels = []
    for seed in range(3):
        sim = trial_scene(seed, specs)
        plans, modes = sample_plans(sim.scene, 8, np.random.default_rng(seed), steps=8)
        assert plans.shape == (8, 8, 2) and len(modes) == 8
        records = [sim.rollout(p).record for p in plans]
        labels += ["collision" if r.collision else "good" if r.success else "fails" for r in records]
    assert {"good", "collision", "fails"} <= set(labels)


def test_the_spec_is_the_simulators():
    from shared.spec import load_spec

    spec = load_spec("push")
    assert spec.image_shape == (S.IMAGE_SIZE, S.IMAGE_SIZE) and spec.action.dim == 2 and spec.proprio.dim == 2
    assert spec.action.max_step_m == S.MAX_STEP_M
    assert spec.action.low == (-S.TABLE_HALF,) * 2 and spec.action.high == (S.TABLE_HALF,) * 2
    assert list(spec.safety_plan.home) == list(S.HOME) and spec.safety_plan.rule == "hold"
    proj = np.array(spec.camera.projection)
    for xy in ([0.1, -0.2], [-0.25, 0.3]):
        h = proj @ np.array([*xy, 0.0, 1.0])
        assert np.allclose(h[:2] / h[2], to_pixels(np.array(xy)))
    plane = spec.depth.plane
    assert plane.camera_height_m == S.CAMERA_HEIGHT
    assert plane.height_of("robot") == S.PUSHER_HEIGHT and plane.height_of("target") == S.BLOCK_HEIGHT
    # the verifier reads predicted blocks, which lag behind the push: it may count less inside, never ask for more
    assert 0 < spec.verifier.geometry["min_in_zone_frac"] <= S.IN_ZONE_FRAC


def test_prototypes_and_distractor_files_match_the_renders():
    from sim.distractor_spec import load_distractors

    proto = json.loads((ROOT / "checkpoints/push/prototypes.json").read_text())["classes"]
    assert tuple(proto["table"]["rgb"]) == S.TABLE_RGB and tuple(proto["pusher"]["rgb"]) == S.PUSHER_RGB
    assert tuple(proto["block"]["rgb"]) == S.BLOCK_RGB and tuple(proto["goal_zone"]["rgb"]) == S.GOAL_RGB
    for name in ("default", "holdout"):   # every push distractor is as high as the plane depth says objects are
        specs = load_distractors(ROOT / f"sim/push/distractors/{name}.json")
        assert all(s.height == (0.03, 0.03) for s in specs)


def test_the_dataset_is_in_the_trainers_contract(tmp_path):
    from services.world_model.train_data import load_episodes
    from sim.push.dataset import write_dataset

    manifest = write_dataset(tmp_path, demos=2, explore=2, steps=3, seed=5)
    eps = load_episodes(tmp_path)
    assert manifest.image_size == 96 and len(eps) == 4
    assert eps.obs.shape == (4, 4, 96, 96, 3) and eps.actions.shape == (4, 3, 2) and eps.proprio.shape == (4, 4, 2)
    assert np.allclose(eps.proprio[:, 1:], np.clip(eps.proprio[:, 1:], -S.REACH, S.REACH))


def test_plan_mode_share_draws_the_demos_from_the_bench_samplers_modes():
    from sim.push import plans as P
    from sim.push.dataset import generate_episode
    from sim.push.simulator import PushSimulator

    seed = 123
    modes = generate_episode(0, seed, 6, plan_mode_share=1.0)["actions"]
    scripted = generate_episode(0, seed, 6, plan_mode_share=0.0)["actions"]
    rng = np.random.default_rng([seed, 0])
    rng.random()                                             # the share's draw
    sim = PushSimulator.from_seed(seed)
    mode = P.MODES[int(rng.integers(len(P.MODES)))]
    assert np.allclose(modes, P.plan_of_mode(mode, sim.scene, rng, 6)) and not np.allclose(modes, scripted)
