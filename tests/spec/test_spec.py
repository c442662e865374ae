"""TaskSpec: specs/kitchen.yaml equals the numbers the code used before the spec; bad specs name file and field."""

import pytest

from gateway.safety import SAFETY_HOME, SAFETY_LIFT_M
from services.verifier.config import DistractorConfig, GeometryConfig, configs_from_spec
from shared import constants as C
from shared.contracts import DEFAULT_INSTRUCTION
from shared.settings import Settings
from shared.spec import SpecError, load_spec, parse_spec, spec_of, spec_path

KITCHEN = spec_path("kitchen").read_text()


def test_kitchen_spec_equals_todays_constants():
    spec = load_spec("kitchen")
    assert spec.image_shape == (C.IMAGE_SIZE, C.IMAGE_SIZE)
    assert spec.action.dim == C.ACTION_DIM
    assert spec.action.low == C.ACTION_LOW and spec.action.high == C.ACTION_HIGH
    assert spec.action.gripper_close_threshold == C.GRIPPER_CLOSE_THRESHOLD
    assert spec.action.max_step_m == C.MAX_STEP_DISTANCE
    assert spec.proprio.dim == C.PROPRIO_DIM
    assert (spec.plans.max_plans, spec.plans.max_steps) == (C.MAX_PLANS, C.MAX_PLAN_STEPS)
    assert tuple(dict.fromkeys(label.role for label in spec.labels)) == C.LABELS
    assert spec.instruction == DEFAULT_INSTRUCTION
    assert tuple(spec.safety_plan.home) == SAFETY_HOME and spec.safety_plan.lift == SAFETY_LIFT_M
    # the values the settings had as defaults before the spec held them
    assert spec.prompt_text == "robot arm. gripper. green pepper. pan. cutting board. stove. object."
    assert (spec.depth.near_m, spec.depth.far_m) == (0.8, 1.6)
    assert configs_from_spec(spec) == (DistractorConfig(), GeometryConfig())


def test_kitchen_projection_is_the_world_models_camera():
    import json

    cfg = json.loads((spec_path("kitchen").parent.parent / "checkpoints/world_model/config.json").read_text())
    assert load_spec("kitchen").camera.projection == cfg["camera_projection"]


def test_spec_is_chosen_by_setting_name_or_path(tmp_path, monkeypatch):
    path = tmp_path / "mine.yaml"
    path.write_text(KITCHEN.replace("name: kitchen", "name: mine").replace("height: 64 ", "height: 48 "))
    assert spec_of(Settings(spec=str(path))).image_shape == (48, 64)
    monkeypatch.setenv("REOI_SPEC", str(path))
    assert spec_of(Settings()).name == "mine"
    assert spec_of(Settings(spec="kitchen")).name == "kitchen"


def test_pixel_thresholds_scale_with_the_image():
    spec = parse_spec(KITCHEN.replace("height: 64 ", "height: 128 ").replace("width: 64 ", "width: 128 "))
    distractors, geometry = configs_from_spec(spec)
    assert geometry.clearance_px == 16.0 and geometry.touch_px == 2 and geometry.min_contact_px == 12
    assert distractors.ring_px == 6 and distractors.reference_blur_sigmas[-1] == 4.0
    assert geometry.depth_tol_m == GeometryConfig().depth_tol_m          # metres do not scale


@pytest.mark.parametrize("edit, field", [
    (("low: -0.6, high: 0.6", "low: 0.6, high: -0.6"), "action.axes.0"),
    (("height: 64 ", "height: -3 "), "camera.height"),
    (("max_plans: 32", "max_plans: 0"), "plans.max_plans"),
    (("role: goal", "role: destination"), "labels.2.role"),
    (("lift_axis: z", "lift_axis: q"), "lift_axis"),
    (("home: [0.0, 0.1, 0.36, 0.0]", "home: [0.0, 0.1, 0.36]"), "home"),
    (("near_m: 0.8", "near_m: 2.8"), "near_m"),
    (("name: kitchen", "name: kitchen\ncolour: blue"), "colour"),
])
def test_a_bad_spec_names_the_file_and_the_field(tmp_path, edit, field):
    path = tmp_path / "bad.yaml"
    text = KITCHEN.replace(*edit)
    assert text != KITCHEN
    path.write_text(text)
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_missing_or_unparsable_spec(tmp_path):
    with pytest.raises(SpecError, match="no such spec file.*kitchen"):
        load_spec("nonexistent")
    (tmp_path / "x.yaml").write_text("camera: [unclosed")
    with pytest.raises(SpecError, match="x.yaml: not valid YAML"):
        load_spec(tmp_path / "x.yaml")
    with pytest.raises(ValueError, match="unknown DistractorConfig fields .'w_tabel'"):
        configs_from_spec(parse_spec(KITCHEN.replace("w_table: 0.0", "w_tabel: 0.0")))
