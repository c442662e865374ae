"""Patch novelty: the bank's maths, its safetensors round trip, serving, and the shipped bank on hand-made scenes."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from services.world_model.novelty import BANK_FILE, BANK_META, NoveltyBank, greedy_coreset, has_bank, nearest_distances
from shared.settings import REPO_ROOT

SHIPPED = REPO_ROOT / "checkpoints" / "world_model"


def test_nearest_distances_match_brute_force():
    rng = np.random.default_rng(0)
    q, b = rng.normal(size=(50, 6)).astype(np.float32), rng.normal(size=(70, 6)).astype(np.float32)
    brute = np.linalg.norm(q[:, None] - b[None], axis=2).min(1)
    np.testing.assert_allclose(nearest_distances(q, b), brute, rtol=1e-4, atol=1e-4)


def test_greedy_coreset_covers_better_than_a_random_subset():
    rng = np.random.default_rng(1)
    points = np.concatenate([rng.normal(size=(900, 4)), rng.normal(size=(20, 4)) + 8.0]).astype(np.float32)
    keep = greedy_coreset(points, 40, seed=0)
    assert len(set(keep.tolist())) == 40
    greedy = nearest_distances(points, points[keep]).max()
    random = nearest_distances(points, points[rng.choice(len(points), 40, replace=False)]).max()
    assert greedy < random
    assert (keep >= 900).any()                         # the rare cluster is kept
    np.testing.assert_array_equal(greedy_coreset(points, 40, seed=0), keep)   # deterministic
    assert len(greedy_coreset(points, 5000)) == len(points)


def test_bank_round_trips_through_safetensors(tmp_path):
    rng = np.random.default_rng(2)
    bank = NoveltyBank(bank=rng.normal(size=(30, 5)).astype(np.float32), threshold=1.25, grid=(2, 3),
                       meta={"backend": "fake", "scene_seeds": [1, 9]})
    bank.save(tmp_path)
    assert has_bank(tmp_path) and (tmp_path / BANK_FILE).exists() and (tmp_path / BANK_META).exists()
    back = NoveltyBank.load(tmp_path)
    np.testing.assert_array_equal(back.bank, bank.bank)
    assert back.threshold == 1.25 and back.grid == (2, 3) and back.meta["scene_seeds"] == [1, 9]
    patches = rng.normal(size=(2, 3, 5)).astype(np.float32)
    np.testing.assert_array_equal(back.ratio_map(patches), bank.ratio_map(patches))
    assert bank.ratio_map(bank.bank[:6].reshape(2, 3, 5)).max() == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ValueError, match="2,3,D"):
        bank.ratio_map(patches[:1])


def test_shipped_bank_is_small_and_says_where_it_came_from():
    bank = NoveltyBank.load(SHIPPED)
    assert (SHIPPED / BANK_FILE).stat().st_size < 2 * 2**20
    assert bank.grid == (8, 8) and bank.dim == 48
    assert bank.meta["distractors"] is None and bank.meta["scene_seeds"] and bank.meta["calibration_scene_seeds"]


@pytest.fixture(scope="module")
def shipped_backend():
    pytest.importorskip("torch")
    from services.world_model.backends.embedded import EmbeddedWorldModel

    return EmbeddedWorldModel(SHIPPED)


def _scene_novelty(backend, seed: int, colour: str):
    """(novelty per pixel with a box of a known class's colour in the corridor, the scene's instance map)."""
    from services.verifier.persistence import novelty_pixels
    from services.world_model.serving import novelty_map
    from sim.palette import PALETTE
    from sim.scene import Distractor
    from sim.simulator import Simulator

    base = Simulator.from_seed(seed)
    box = Distractor(name="box", shape="box", center=(0.0, base.scene.layout.pepper[1] * 0.5), footprint=(0.1, 0.1),
                     height=0.1, color=PALETTE[colour])
    obs = Simulator(dataclasses.replace(base.scene, distractors=[box])).reset()
    return novelty_pixels(novelty_map(backend, SHIPPED, obs.rgb), obs.instances.shape), obs.instances


@pytest.mark.parametrize("seed, colour", [(0, "pepper"), (1, "robot_link"), (2, "cutting_board")])
def test_known_object_scores_low_novel_object_of_a_known_colour_scores_high(shipped_backend, seed, colour):
    from sim.scene import FIRST_DISTRACTOR_ID, PEPPER_ID

    novelty, instances = _scene_novelty(shipped_backend, seed, colour)
    pepper = float(np.median(novelty[instances == PEPPER_ID]))
    box = float(np.median(novelty[instances >= FIRST_DISTRACTOR_ID]))
    assert pepper < 0.6, f"the pepper (known) scores {pepper:.2f}"
    assert box > 0.7 and box > pepper + 0.2, f"a {colour}-coloured box (novel) scores {box:.2f}, the pepper {pepper:.2f}"


def test_serving_returns_the_novelty_grid_only_with_a_bank(shipped_backend, tmp_path):
    from services.world_model.backends.embedded import EmbeddedWorldModel
    from services.world_model.serving import WorldModelServing
    from shared.contracts import RolloutRequest
    from shared.tensors import encode_array
    from sim.simulator import Simulator

    obs = Simulator.from_seed(3).reset()
    request = RolloutRequest(observations=encode_array(obs.rgb[None]), plans=encode_array(
        np.tile(np.r_[obs.proprio[:3], 0.0].astype(np.float32), (1, 2, 1))), return_novelty=True)
    grid = WorldModelServing(shipped_backend).rollout(request).novelty.to_numpy("novelty")
    assert grid.shape == (8, 8) and grid.dtype == np.float32 and (grid >= 0).all()
    assert WorldModelServing(shipped_backend).rollout(request.model_copy(update={"return_novelty": False})).novelty is None
    bare = tmp_path / "wm"
    shutil.copytree(SHIPPED, bare, ignore=shutil.ignore_patterns("novelty_bank*"))
    assert WorldModelServing(EmbeddedWorldModel(bare)).rollout(request).novelty is None
