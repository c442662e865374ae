"""Simulator: determinism, observation contract, grasp / release / collision / success events."""

from __future__ import annotations

import numpy as np
from tests.sim.sim_test_scenes import PAN_XY, corridor_box, make_scene, pick_and_place

from shared.constants import IMAGE_SIZE, PROPRIO_DIM
from sim.scene import PEPPER_ID, PEPPER_RADII
from sim.simulator import Simulator


def test_same_seed_same_frames_and_different_seed_differs():
    plan = pick_and_place()
    a, b, c = Simulator.from_seed(7), Simulator.from_seed(7), Simulator.from_seed(8)
    ra, rb, rc = a.rollout(plan), b.rollout(plan), c.rollout(plan)
    assert np.array_equal(a.reset().rgb, b.reset().rgb)
    assert np.array_equal(ra.rgb, rb.rgb) and np.array_equal(ra.depth, rb.depth)
    assert np.array_equal(ra.instances, rb.instances)
    assert not np.array_equal(a.reset().rgb, c.reset().rgb)


def test_observation_contract(scene):
    sim = Simulator(scene)
    obs = sim.reset()
    assert obs.rgb.shape == (IMAGE_SIZE, IMAGE_SIZE, 3) and obs.rgb.dtype == np.uint8
    assert obs.proprio.shape == (PROPRIO_DIM,) and obs.proprio.dtype == np.float32
    assert obs.depth.dtype == np.float32 and obs.instances.dtype == np.int32
    assert np.all(obs.depth > 0)
    known = {info.id for info in sim.instance_table}
    assert set(np.unique(obs.instances)) - {0} <= known
    assert (obs.instances == PEPPER_ID).sum() >= 4   # the pepper is at least a few pixels


def test_pick_and_place_succeeds(scene):
    sim = Simulator(scene)
    events = [sim.step(a)[1] for a in pick_and_place()]
    assert [e.grasped for e in events].index(True) == 2
    assert [e.released for e in events].index(True) == 6
    assert not any(e.collision for e in events)
    assert events[-1].success and sim.record.success and sim.pepper_in_pan()
    pan = scene.layout.pan
    assert abs(sim.pepper_position[2] - (pan.floor_z + PEPPER_RADII[2])) < 1e-6


def test_missed_grasp_leaves_pepper(scene):
    sim = Simulator(scene)
    events = [sim.step(a)[1] for a in pick_and_place(grasp_offset=0.08)]
    assert not any(e.grasped for e in events) and not sim.record.success
    assert np.allclose(sim.pepper_position, scene.layout.pepper)


def test_low_transit_collides_with_corridor_distractor():
    sim = Simulator(make_scene([corridor_box()]))
    sim.rollout(pick_and_place(z_transit=0.35))
    assert not sim.rollout(pick_and_place(z_transit=0.35)).record.collision
    roll = sim.rollout(pick_and_place(z_transit=0.09))
    assert roll.record.collision and "test_box" in roll.record.collided_with
    assert not roll.record.success            # the pepper lands in the pan, but it collided


def test_table_and_board_collisions(scene):
    sim = Simulator(scene)
    _, ev = sim.step((0.0, -0.2, 0.0, 0))
    assert ev.collision and ev.collided_with == ["table"]
    sim.reset()
    board_x, board_y = scene.layout.board.center
    _, ev = sim.step((board_x + 0.08, board_y, 0.03, 0))
    assert "cutting_board" in ev.collided_with


def test_released_pepper_falls_onto_table(scene):
    sim = Simulator(scene)
    for a in pick_and_place()[:4]:
        sim.step(a)
    sim.step((0.0, -0.2, 0.3, 1))
    _, ev = sim.step((0.0, -0.2, 0.3, 0))
    assert ev.released and not ev.success
    assert np.allclose(sim.pepper_position, (0.0, -0.2, PEPPER_RADII[2]))


def test_move_is_capped_and_rollout_restores_state(scene):
    sim = Simulator(scene)
    before = sim.proprio().copy()
    roll = sim.rollout(np.array([[*PAN_XY, 0.3, 0.0]]))
    assert np.linalg.norm(roll.proprio[0, :3] - before[:3]) <= 0.45 + 1e-6
    assert np.array_equal(sim.proprio(), before) and sim.record.steps == 0
