"""World-model service: HTTP layer over a fake backend, input errors, the embedded backend on a
tiny randomly initialised checkpoint written through the model's own checkpoint functions."""

from __future__ import annotations

import numpy as np
import pytest

from services.world_model.app import create_app
from services.world_model.backends.base import WorldModelBackend
from shared.constants import ACTION_HIGH, ACTION_LOW, IMAGE_SIZE
from shared.contracts import RolloutResponse

from tests.services.conftest import (
    check_readiness_waits_for_backend, client_with_backend, error_fields, frames, join_loader, tensor_json,
)

PATCHES, DIM = 4, 8


class FakeWorldModel(WorldModelBackend):
    """Every predicted frame repeats the last observation; records the batch sizes it saw."""

    name = "fake"

    def __init__(self):
        self.batches: list[int] = []

    def rollout(self, observations, plans, proprio):
        b, t = plans.shape[:2]
        self.batches.append(b)
        frames_out = np.broadcast_to(observations[-1], (b, t, *observations.shape[1:])).copy()
        return {"frames": frames_out, "latents": np.zeros((b, t, PATCHES, DIM), np.float32),
                "obs_latent": np.zeros((PATCHES, DIM), np.float32)}


def plans(b: int = 3, t: int = 5, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(ACTION_LOW, ACTION_HIGH, (b, t, 4)).astype(np.float32)


def body(observations: np.ndarray | None = None, plan_batch: np.ndarray | None = None, **extra) -> dict:
    obs = frames(2) if observations is None else observations
    return {"observations": tensor_json(obs), "plans": tensor_json(plans() if plan_batch is None else plan_batch), **extra}


def test_rollout_returns_b_by_t_frames_in_one_backend_call():
    backend = FakeWorldModel()
    with client_with_backend(create_app, backend) as client:
        response = client.post("/v1/rollout", json=body(return_latents=True, proprio=[0.0, 0.1, 0.3, 0.0]))
    assert response.status_code == 200, response.text
    out = RolloutResponse.model_validate(response.json())
    assert out.frames.to_numpy().shape == (3, 5, IMAGE_SIZE, IMAGE_SIZE, 3)
    assert out.latents.to_numpy().shape == (3, 5, PATCHES, DIM) and out.obs_latent.to_numpy().shape == (PATCHES, DIM)
    assert backend.batches == [3] and out.model == "fake"


def test_latents_only_when_asked():
    with client_with_backend(create_app, FakeWorldModel()) as client:
        out = client.post("/v1/rollout", json=body()).json()
    assert out["latents"] is None and out["obs_latent"] is None


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda b: b["observations"].update(data="%%%"), "observations"),                      # not base64
        (lambda b: b.update(observations=tensor_json(frames(4))), "observations"),             # > 3 frames
        (lambda b: b.update(observations=tensor_json(np.zeros((1, 32, 32, 3), np.uint8))), "observations"),
        (lambda b: b.update(observations=tensor_json(frames(1).astype(np.float32))), "observations"),
        (lambda b: b.update(plans=tensor_json(plans().astype(np.float64)[..., :3].astype(np.float32))), "plans"),
        (lambda b: b.update(plans=tensor_json(plans().astype(np.int32))), "plans"),
        (lambda b: b.update(plans=tensor_json(np.zeros((0, 5, 4), np.float32))), "plans"),
        (lambda b: b.update(plans=tensor_json(np.zeros((2, 40, 4), np.float32))), "plans"),
        (lambda b: b["plans"].update(shape=[3, 5, 5]), "plans"),                                 # bytes != shape
        (lambda b: b.update(proprio=[0.0, 0.0]), "proprio"),
    ],
)
def test_bad_inputs_are_422_naming_the_field(change, field):
    request = body()
    change(request)
    with client_with_backend(create_app, FakeWorldModel()) as client:
        response = client.post("/v1/rollout", json=request)
    assert response.status_code == 422, response.text
    assert error_fields(response)[0].split(".")[0] == field


@pytest.mark.parametrize("value, axis", [(np.nan, "x"), (np.inf, "z"), (0.9, "x"), (-0.1, "gripper")])
def test_non_finite_or_out_of_range_actions(value, axis):
    batch = plans()
    batch[1, 2, {"x": 0, "y": 1, "z": 2, "gripper": 3}[axis]] = value
    with client_with_backend(create_app, FakeWorldModel()) as client:
        response = client.post("/v1/rollout", json=body(plan_batch=batch))
    assert response.status_code == 422
    detail = response.json()["detail"][0]
    assert detail["field"] == "plans" and "plan 1 step 2" in detail["message"] and axis in detail["message"]


def test_oversized_body_is_413():
    with client_with_backend(create_app, FakeWorldModel(), max_body_mb=0.03) as client:
        response = client.post("/v1/rollout", json=body(observations=frames(3)))
    assert response.status_code == 413 and error_fields(response) == ["body"]


def test_readiness_waits_for_the_backend():
    check_readiness_waits_for_backend(create_app, "world_model", FakeWorldModel(),
                                      lambda client: client.post("/v1/rollout", json=body()))


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch = pytest.importorskip("torch")
    from services.world_model.model.checkpoint import save_checkpoint
    from services.world_model.model.config import WorldModelConfig
    from services.world_model.model.world_model import WorldModel

    torch.manual_seed(0)
    cfg = WorldModelConfig(latent_dim=8, pred_width=16, pred_depth=1, pred_heads=2, action_emb_dim=4, proprio_emb_dim=4,
                           encoder_channels=(8, 8), decoder_channels=(8, 8, 8))
    return save_checkpoint(WorldModel(cfg).eval(), tmp_path_factory.mktemp("wm") / "tiny", meta={"steps": 0})


def test_embedded_backend_rolls_out_a_batch(tiny_checkpoint):
    from services.world_model.backends.embedded import EmbeddedWorldModel

    backend = EmbeddedWorldModel(tiny_checkpoint)
    out = backend.rollout(frames(2), plans(3, 4), np.array([0.0, 0.0, 0.3, 0.0], np.float32))
    assert out["frames"].shape == (3, 4, IMAGE_SIZE, IMAGE_SIZE, 3) and out["frames"].dtype == np.uint8
    assert out["latents"].shape == (3, 4, 64, 8) and out["obs_latent"].shape == (64, 8)
    assert backend.model == "tiny@0" and backend.max_history == 3


def test_embedded_backend_through_the_app_loader(tiny_checkpoint):
    from fastapi.testclient import TestClient

    from shared.settings import Settings
    from tests.auth_fixtures import SERVICE_HEADERS

    settings = Settings(world_model_checkpoint=tiny_checkpoint)
    with TestClient(create_app(settings), headers=SERVICE_HEADERS) as client:
        join_loader("world_model")
        response = client.post("/v1/rollout", json=body(plan_batch=plans(2, 3)))
    assert response.status_code == 200, response.text
    assert RolloutResponse.model_validate(response.json()).frames.to_numpy().shape == (2, 3, IMAGE_SIZE, IMAGE_SIZE, 3)


def test_missing_checkpoint_is_reported_by_readyz(tmp_path):
    from fastapi.testclient import TestClient

    from shared.settings import Settings

    with TestClient(create_app(Settings(world_model_checkpoint=tmp_path / "none"))) as client:
        join_loader("world_model")
        ready = client.get("/readyz")
    assert ready.status_code == 503 and "no world-model checkpoint" in ready.json()["error"]


@pytest.mark.e2e
def test_world_model_process_serves_a_checkpoint(tiny_checkpoint, tmp_path):
    import httpx

    from reoi.stack import Stack, free_port

    stack = Stack(["world_model"], ports={"world_model": free_port()}, log_dir=tmp_path, ready_timeout_s=120,
                  env={"REOI_WORLD_MODEL_CHECKPOINT": str(tiny_checkpoint)})
    with stack, httpx.Client(trust_env=False, timeout=60, headers=stack.service_headers) as client:
        response = client.post(stack.urls["world_model"] + "/v1/rollout", json=body(plan_batch=plans(4, 6)))
        ready = client.get(stack.urls["world_model"] + "/readyz").json()
    assert response.status_code == 200, response.text
    assert RolloutResponse.model_validate(response.json()).frames.to_numpy().shape == (4, 6, IMAGE_SIZE, IMAGE_SIZE, 3)
    assert ready["backend"] == "embedded" and ready["model"] == "tiny@0"
