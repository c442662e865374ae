"""Dataset writer/loader round trip on a tiny dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shared.constants import ACTION_HIGH, ACTION_LOW
from sim.dataset import FORMAT, KIND_DEMO, KIND_EXPLORE, load_dataset, write_dataset
from sim.simulator import Simulator

STEPS = 5


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    manifest = write_dataset(out, demos=2, explore=2, steps=STEPS, seed=3, shard_size=3, with_gt=True,
                             plan_paced_fraction=0.5)
    return out, manifest


def test_manifest_and_arrays(tiny):
    out, manifest = tiny
    raw = json.loads((out / "manifest.json").read_text())
    assert raw["format"] == FORMAT and raw["image_size"] == 64 and raw["steps"] == STEPS
    assert raw["episodes"] == 4 and raw["kinds"] == {"demo": 2, "explore": 2}
    assert raw["plan_paced_fraction"] == 0.5
    assert [s["episodes"] for s in raw["shards"]] == [3, 1]
    assert raw["action_low"] == list(ACTION_LOW) and raw["action_high"] == list(ACTION_HIGH)
    data = load_dataset(out)
    assert data["obs"].shape == (4, STEPS + 1, 64, 64, 3) and data["obs"].dtype == np.uint8
    assert data["actions"].shape == (4, STEPS, 4) and data["actions"].dtype == np.float32
    assert data["proprio"].shape == (4, STEPS + 1, 4)
    assert data["depth"].dtype == np.float16 and data["instances"].dtype == np.int16
    assert list(data["kind"]) == [KIND_DEMO, KIND_DEMO, KIND_EXPLORE, KIND_EXPLORE]
    assert data["manifest"].episodes == 4


def test_episodes_replay_from_their_scene_seed(tiny):
    data = load_dataset(tiny[0])
    for i in (0, 3):
        sim = Simulator.from_seed(int(data["scene_seed"][i]))
        assert np.array_equal(sim.reset().rgb, data["obs"][i, 0])
        roll = sim.rollout(data["actions"][i])
        assert np.array_equal(roll.rgb, data["obs"][i, 1:])
        assert np.allclose(roll.proprio, data["proprio"][i, 1:])


def test_tampered_manifest_is_rejected(tiny, tmp_path):
    out = tiny[0]
    for f in out.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    raw = json.loads((tmp_path / "manifest.json").read_text())
    raw["episodes"] = 5
    (tmp_path / "manifest.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="add up"):
        load_dataset(tmp_path)
    raw["episodes"], raw["format"] = 4, "other/9"
    (tmp_path / "manifest.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError):
        load_dataset(tmp_path)


def test_demo_modes_are_recorded_and_unknown_ones_refused(tmp_path):
    manifest = write_dataset(tmp_path / "miss", demos=2, explore=0, steps=STEPS, seed=1, demo_modes=["miss_grasp"])
    assert manifest.demo_modes == ["miss_grasp"]
    assert json.loads((tmp_path / "miss" / "manifest.json").read_text())["demo_modes"] == ["miss_grasp"]
    with pytest.raises(ValueError, match="unknown demo modes"):
        write_dataset(tmp_path / "bad", demos=1, explore=0, steps=STEPS, demo_modes=["teleport"])
