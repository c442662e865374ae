"""Spec fields a second embodiment needs: the `hold` safety rule, `push_to_zone`, plane depth, per-spec settings."""

from pathlib import Path

import numpy as np
import pytest

from gateway.safety import default_safety_plan
from shared.settings import REPO_ROOT, Settings
from shared.spec import SpecError, load_spec, parse_spec, spec_path

PUSH_LIKE = str(Path(__file__).resolve().with_name("push_like.yaml"))
TEXT = spec_path(PUSH_LIKE).read_text()


def edited(*edits) -> str:
    text = TEXT
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return text


def test_push_like_spec_loads():
    spec = load_spec(PUSH_LIKE)
    assert spec.image_shape == (96, 96) and spec.action.dim == 2 and spec.proprio.dim == 2
    assert spec.safety_plan.rule == "hold" and spec.verifier.task_rule == "push_to_zone"
    assert spec.depth.plane.height_of("robot") == 0.05 and spec.depth.plane.height_of("goal") == 0.0


def test_hold_keeps_the_pusher_where_it_is():
    spec = load_spec(PUSH_LIKE)
    plan = default_safety_plan([0.1, -0.05], 5, spec)
    assert plan.shape == (5, 2) and plan.dtype == np.float32
    np.testing.assert_allclose(plan, np.tile([0.1, -0.05], (5, 1)))
    np.testing.assert_allclose(default_safety_plan(None, 3, spec), np.tile([0.0, -0.2], (3, 1)))   # home


def test_hold_and_lift_still_needs_a_lift_axis():
    with pytest.raises(SpecError, match="lift_axis"):
        parse_spec(edited(("rule: hold\n", "rule: hold_and_lift\n")))


def test_plane_heights_name_roles():
    with pytest.raises(SpecError, match="heights_m"):
        parse_spec(edited(("robot: 0.05,", "pusher: 0.05,")))


def test_a_spec_may_only_default_the_listed_settings():
    with pytest.raises(SpecError, match="api_keys_file"):
        parse_spec(edited(("  depth_backend: plane\n", "  depth_backend: plane\n  api_keys_file: /tmp/k\n")))


def test_spec_settings_are_defaults_the_environment_overrides(monkeypatch, tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(edited(("  depth_backend: plane\n", "  depth_backend: plane\n  depth_checkpoint: checkpoints/x\n")))
    settings = Settings(spec=str(path))
    assert settings.depth_backend == "plane" and settings.world_model_substep_m == 0
    assert settings.depth_checkpoint == REPO_ROOT / "checkpoints" / "x"            # relative to the repository
    assert "depth_backend" not in settings.model_fields_set                        # still a default
    monkeypatch.setenv("REOI_DEPTH_BACKEND", "embedded")
    assert Settings(spec=str(path)).depth_backend == "embedded"
    assert Settings(spec=str(path), depth_backend="depth_anything").depth_backend == "depth_anything"
    assert Settings(spec="kitchen").depth_backend == "embedded"                    # the kitchen sets none


def test_a_bad_spec_leaves_the_settings_to_spec_of(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: [")
    assert Settings(spec=str(path)).depth_backend == "embedded"


def test_the_shipped_push_spec_names_its_files_and_its_stages_fit_it():
    from services.depth.backends.plane import PlaneDepth
    from services.segmentation.backends.opencv import OpenCVSegmentation
    from services.verifier.backends.geometric import GeometricBackend

    push = load_spec("push")
    settings = Settings(spec="push")
    assert settings.world_model_checkpoint == REPO_ROOT / "checkpoints" / "push" / "world_model"
    assert settings.depth_backend == "plane" and settings.segmentation_prototypes.is_file()
    assert PlaneDepth.from_settings(settings).spec_mismatches(push) == []
    assert OpenCVSegmentation.from_settings(settings).spec_mismatches(push) == []
    assert GeometricBackend.from_settings(settings).task_rule == "push_to_zone"
    kitchen = Settings(spec="kitchen")                      # the kitchen keeps its own defaults
    assert kitchen.world_model_checkpoint == REPO_ROOT / "checkpoints" / "world_model"
    assert kitchen.segmentation_prototypes is None and kitchen.depth_backend == "embedded"
