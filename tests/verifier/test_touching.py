"""Issue 14 item 4: a distractor touching a known object of a similar colour is separated from it.

The known case: scene seed 579362555 of the benchmark with alt.json (checker crates, blue and yellow) and holdout.json
(striped paint cans, blue and white): two of its three distractors stand against the robot's base, and the
segmentation files their slate-blue and yellow pixels under the robot. The shipped world model's patch novelty splits
them off (`persistence.split_pieces`) as regions of their own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.verifier.config import DistractorConfig
from services.verifier.persistence import novelty_pixels, propose_regions
from tests.verifier.test_novelty_cues import _grid, arm_and_crate

TOUCHING_SEED = 579362555
SHIPPED = Path(__file__).resolve().parents[2] / "checkpoints" / "world_model"


def test_a_split_piece_grows_from_its_novel_core_over_the_fading_edge_of_the_patch_map():
    frame0, id_map, instances = arm_and_crate(30)             # a wide crate touching the arm, read as gripper
    novel = _grid([(4, 5)], value=1.5)                        # the core patch is novel, its neighbours less so
    novel[4, 3:5] = novel[4, 6] = 0.85
    crate = np.zeros_like(id_map, bool)
    crate[30:38, 30:52] = True
    grown = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape), DistractorConfig(), instances)
    seeds_only = propose_regions(frame0, id_map, novelty_pixels(novel, id_map.shape),
                                 DistractorConfig(split_grow_ratio=0.9), instances)
    assert len(grown) == 1 and len(seeds_only) == 1
    assert (grown[0] & crate).sum() > (seeds_only[0] & crate).sum() + 20
    assert not grown[0][:24].any(), "the arm above the table stays the robot"


@pytest.fixture(scope="module")
def touching_scenes():
    pytest.importorskip("torch")
    from services.segmentation.backends import load_backend
    from services.world_model.backends.embedded import EmbeddedWorldModel
    from services.world_model.serving import novelty_map
    from shared.settings import Settings
    from sim.distractor_spec import load_distractors
    from sim.simulator import Simulator

    segmentation = load_backend(Settings(segmentation_backend="opencv"))
    world_model = EmbeddedWorldModel(SHIPPED, torch_threads=1)
    out = {}
    for name in ("alt.json", "holdout.json"):
        sim = Simulator.from_seed(TOUCHING_SEED, distractors=load_distractors(Path("sim/distractors") / name),
                                  n_distractors=(1, 3))      # as sim.bench.trials.make_trial draws it
        obs = sim.observe()
        id_maps, instances = segmentation.segment(obs.rgb[None])
        out[name] = (obs.rgb, obs.instances, id_maps[0], instances[0], novelty_map(world_model, SHIPPED, obs.rgb))
    return out


@pytest.mark.parametrize("name", ["alt.json", "holdout.json"])
def test_two_distractors_against_the_robots_base_are_split_off_the_robot(touching_scenes, name):
    from sim.scene import FIRST_DISTRACTOR_ID

    rgb, truth, id_map, instances, novelty = touching_scenes[name]
    robot = np.isin(id_map, [i.id for i in instances if i.label == "robot"])
    touching = [g for g in np.unique(truth[truth >= FIRST_DISTRACTOR_ID]) if (robot & (truth == g)).mean() > 0]
    touching = [g for g in touching if (robot & (truth == g)).sum() >= 0.3 * (truth == g).sum()]
    assert len(touching) == 2, "the scene is the known case: two distractors the segmentation joined to the robot"
    regions = propose_regions(rgb, id_map, novelty_pixels(novelty, id_map.shape), DistractorConfig(), instances)
    proposed = np.zeros(id_map.shape, bool)
    for region in regions:
        proposed |= region
    for g in touching:
        share = proposed[truth == g].mean()
        assert share >= 0.3, f"distractor {g}: only {share:.0%} of it split off the robot"
    assert (truth[proposed] >= FIRST_DISTRACTOR_ID).mean() >= 0.8, "the split regions are the distractors, not the robot"
