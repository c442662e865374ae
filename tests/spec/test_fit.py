"""Checkpoints carry the part of the spec they were trained for; a service refuses a spec that does not fit."""

from __future__ import annotations

import json
import shutil

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from services.depth import fit as depth_fit
from services.world_model import fit as wm_fit
from shared.settings import Settings, get_settings
from shared.spec import load_spec
from tests.spec.helpers import PLANAR, WIDE, write_spec
from tests.verifier.test_app import _settled
from tests.auth_fixtures import SERVICE_HEADERS

settings = Settings()


def test_shipped_checkpoints_fit_the_kitchen_spec():
    kitchen = load_spec("kitchen")
    assert wm_fit.checkpoint_mismatches(settings.world_model_checkpoint, kitchen) == []
    assert depth_fit.checkpoint_mismatches(settings.depth_checkpoint, kitchen) == []
    trained = wm_fit.trained_for(settings.world_model_checkpoint)
    assert trained["image"] == (64, 64) and trained["action_dim"] == 4 and trained["num_hist"] == 3
    assert trained["frameskip"] == 1 and len(trained["action_std"]) == 4


def test_mismatches_name_what_differs(tmp_path):
    wide, planar = load_spec(write_spec(tmp_path, WIDE, "w.yaml")), load_spec(write_spec(tmp_path, PLANAR, "p.yaml"))
    (image,) = wm_fit.checkpoint_mismatches(settings.world_model_checkpoint, wide)
    assert "image" in image and "64x64" in image and "48x64" in image
    problems = " ".join(wm_fit.checkpoint_mismatches(settings.world_model_checkpoint, planar))
    assert "action.dim" in problems and "4-d actions, the spec has 2" in problems and "proprio" in problems
    assert any("image" in m for m in depth_fit.checkpoint_mismatches(settings.depth_checkpoint, wide))


def test_old_checkpoint_without_fields_gets_the_defaults(tmp_path):
    cfg = json.loads((settings.world_model_checkpoint / "config.json").read_text())
    for key in ("image_size", "action_dim", "proprio_dim", "frameskip", "num_hist"):
        cfg.pop(key)
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    assert wm_fit.trained_for(tmp_path)["image"] == (64, 64)
    assert wm_fit.checkpoint_mismatches(tmp_path, load_spec("kitchen")) == []
    (tmp_path / "config.json").write_text(json.dumps({"widths": [8, 16, 32, 64, 96]}))
    assert depth_fit.checkpoint_mismatches(tmp_path, load_spec("kitchen")) == []


def test_depth_range_outside_the_checkpoint(tmp_path):
    far = load_spec(write_spec(tmp_path, (("far_m: 1.6", "far_m: 12.0"),)))
    (problem,) = depth_fit.checkpoint_mismatches(settings.depth_checkpoint, far)
    assert "depth" in problem and "12.0" in problem


@pytest.mark.slow
def test_world_model_service_refuses_a_spec_its_checkpoint_does_not_fit(tmp_path):
    from services.world_model.app import create_app

    with TestClient(create_app(Settings(spec=str(write_spec(tmp_path, WIDE)))), headers=SERVICE_HEADERS) as client:
        ready = _settled(client)
        assert ready.status_code == 503
        error = ready.json()["error"]
        assert "does not fit spec 'wide'" in error and "64x64" in error and "48x64" in error
        info = client.get("/v1/info").json()
        assert info["ready"] is False and info["spec"]["image"] == {"height": 48, "width": 64}


def test_depth_service_refuses_a_spec_its_checkpoint_does_not_fit(tmp_path):
    from services.depth.app import create_app

    folder = tmp_path / "ckpt"
    shutil.copytree(settings.depth_checkpoint, folder)
    with TestClient(create_app(Settings(spec=str(write_spec(tmp_path, WIDE)), depth_checkpoint=folder)), headers=SERVICE_HEADERS) as client:
        ready = _settled(client)
        assert ready.status_code == 503 and "does not fit spec 'wide'" in ready.json()["error"]


@pytest.fixture
def cli_env(monkeypatch):
    monkeypatch.setenv("REOI_SPEC", "kitchen")      # restored afterwards: the CLI exports its --spec
    yield
    get_settings.cache_clear()


def test_cli_names_a_bad_spec_and_a_checkpoint_mismatch(tmp_path, cli_env):
    from reoi.cli import app

    bad = write_spec(tmp_path, (("max_steps: 32", "max_steps: -1"),), "bad.yaml")
    result = CliRunner().invoke(app, ["serve", "world_model", "--spec", str(bad)])
    text = "".join(result.output.replace("│", " ").split())    # rich wraps the message in a box
    assert result.exit_code == 2 and "bad.yaml" in text and "plans.max_steps" in text
    result = CliRunner().invoke(app, ["serve", "world-model", "--spec", str(write_spec(tmp_path, WIDE))])
    assert result.exit_code == 2, result.output
    assert "does not fit spec 'wide'" in " ".join(result.output.replace("│", " ").split())


def test_the_trust_region_carries_its_action_bounds(tmp_path):
    import numpy as np

    from services.world_model.trust_region import fit_embedding, fit_trust_region, load_trust_region, save_trust_region

    shipped = load_trust_region(settings.world_model_checkpoint)        # built before the bounds were stored
    assert shipped.embedding.action_low == load_spec("kitchen").action.low
    rng = np.random.default_rng(0)
    lat, plans = rng.normal(size=(20, 4, 3)), rng.uniform(-1, 1, (20, 3, 2))
    emb = fit_embedding(lat, plans, k=2, low=(-1.0, -1.0), high=(1.0, 1.0))
    region = fit_trust_region(emb.embed(lat, plans), rng.uniform(0, 1, 20), threshold=0.5)
    region.embedding = emb
    save_trust_region(region, tmp_path)
    loaded = load_trust_region(tmp_path).embedding
    assert (loaded.action_low, loaded.action_high) == ((-1.0, -1.0), (1.0, 1.0))
    assert np.allclose(loaded.plan_block(plans), emb.plan_block(plans), atol=1e-5)


def test_the_colour_segmenter_refuses_labels_it_does_not_know(tmp_path):
    from services.segmentation.backends.opencv import OpenCVSegmentation

    backend = OpenCVSegmentation()
    assert backend.spec_mismatches(load_spec("kitchen")) == []
    block = load_spec(write_spec(tmp_path, (("{name: pepper, role: target, prompts: [green pepper]}",
                                             "{name: block, role: target, prompts: [red block]}"),
                                            ("{name: stove, role: support", "{name: stove, role: goal"))))
    problems = backend.spec_mismatches(block)
    assert len(problems) == 2 and "'block' (target)" in problems[0] and "role goal in the spec, support" in problems[1]
