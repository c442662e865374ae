"""REOI_TORCH_DTYPE=bfloat16: the embedded world model and depth network under autocast where the device computes
bfloat16 natively (services.torch_device.compute_dtype), float32 elsewhere; outputs keep their dtypes, stay close to
float32's, and the rows stay bit for bit the same across merged batches and thread counts, as in float32."""

from __future__ import annotations

import logging

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import services.torch_device as torch_device  # noqa: E402
from services.depth.backends.embedded import EmbeddedDepth  # noqa: E402
from services.world_model.backends.embedded import EmbeddedWorldModel  # noqa: E402
from shared.settings import Settings  # noqa: E402
from tests.polling import wait_for  # noqa: E402
from tests.world_model.test_batched_rollout import request  # noqa: E402

CPU = torch.device("cpu")
needs_bf16 = pytest.mark.skipif(not torch_device.has_fast_bfloat16(CPU), reason="this CPU has no native bfloat16")


def test_to_host_brings_half_precision_home_as_float32():
    out = torch_device.to_host({"x": torch.tensor([1.5, -2.0], dtype=torch.bfloat16), "u": torch.tensor([3], dtype=torch.uint8)})
    assert out["x"].dtype == np.float32 and out["x"].tolist() == [1.5, -2.0] and out["u"].dtype == np.uint8


def test_bfloat16_without_native_support_falls_back_to_float32(monkeypatch, caplog):
    assert torch_device.compute_dtype("float32", CPU, "depth") is None
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    with caplog.at_level(logging.WARNING, logger="services.torch_device"):
        assert torch_device.compute_dtype("bfloat16", CPU, "depth") is None
    assert "no native bfloat16" in caplog.text
    depth = EmbeddedDepth(Settings().depth_checkpoint, torch_dtype="bfloat16")
    assert depth.dtype is None
    with pytest.raises(ValueError, match="torch dtype"):
        torch_device.compute_dtype("float16", CPU, "depth")


def test_the_settings_pick_each_backends_dtype(monkeypatch):
    seen = {}
    monkeypatch.setattr(torch_device, "compute_dtype", lambda name, device, who: seen.setdefault(who, name) and None)
    settings = Settings(torch_dtype="bfloat16", depth_torch_dtype="float32")
    EmbeddedWorldModel.from_settings(settings)
    EmbeddedDepth.from_settings(settings)
    assert seen == {"world model": "bfloat16", "depth": "float32"}


@pytest.fixture(scope="module")
def backends():
    ck = Settings()
    return {name: EmbeddedWorldModel(ck.world_model_checkpoint, substep_m=0.12, torch_dtype=name)
            for name in ("float32", "bfloat16")}


@needs_bf16
def test_bfloat16_rollouts_are_close_to_float32_and_row_stable(backends):
    near, far = request(1, 8, 4, 0.03), request(2, 9, 4, 0.2)
    fp32, bf16 = backends["float32"], backends["bfloat16"]
    assert bf16.runtime.dtype == torch.bfloat16 and fp32.runtime.dtype is None
    a, b = fp32.rollout(*far), bf16.rollout(*far)
    assert b["frames"].dtype == np.uint8 and b["latents"].dtype == np.float32 and b["obs_latent"].dtype == np.float32
    grey = np.abs(a["frames"].astype(int) - b["frames"].astype(int))
    assert 0 < grey.mean() < 3, "bfloat16 changes the frames a little, not a lot"
    alone = [bf16.rollout(*near), bf16.rollout(*far)]
    together = bf16.rollout_batch([near, far])
    for one, both in zip(alone, together):  # merged batches stay bit for bit, as in float32
        for key in ("frames", "latents", "obs_latent"):
            np.testing.assert_array_equal(one[key], both[key])
    with bf16.intra_op_threads(2):
        np.testing.assert_array_equal(bf16.rollout(*far)["frames"], alone[1]["frames"])


@needs_bf16
def test_bfloat16_depth_is_close_and_chunk_stable():
    images = np.random.default_rng(0).integers(0, 256, (40, 64, 64, 3), dtype=np.uint8)
    ck = Settings().depth_checkpoint
    fp32 = EmbeddedDepth(ck, chunk=16).estimate(images)
    bf16 = EmbeddedDepth(ck, chunk=16, torch_dtype="bfloat16")
    assert bf16.dtype == torch.bfloat16
    out = bf16.estimate(images)
    assert out.dtype == np.float32 and 0 < np.abs(out - fp32).mean() < 0.01          # metres
    np.testing.assert_array_equal(EmbeddedDepth(ck, chunk=0, torch_dtype="bfloat16").estimate(images), out)



@pytest.mark.parametrize("service", ["world_model", "depth"])
def test_info_says_what_the_torch_backend_computes_in(service, monkeypatch):
    from fastapi.testclient import TestClient

    from services.depth.app import create_app as depth_app
    from services.world_model.app import create_app as world_model_app
    from tests.auth_fixtures import SERVICE_HEADERS

    settings = Settings()
    if service == "world_model":
        app, backend = world_model_app(settings), EmbeddedWorldModel.from_settings(settings)
        holder = backend.runtime
    else:
        app, backend = depth_app(settings), EmbeddedDepth.from_settings(settings)
        holder = backend
    with TestClient(app, headers=SERVICE_HEADERS) as client:
        # the app loads its own backend in the background: swap ours in only once that load is done, or the load
        # could land after the swap (it did on a loaded machine)
        wait_for(lambda: client.get("/readyz").status_code == 200, 120, f"{service} ready")
        app.state.backend = backend
        default = client.get("/v1/info").json()["precision"]
        monkeypatch.setattr(holder, "dtype", torch.bfloat16)
        reduced = client.get("/v1/info").json()["precision"]
    assert (default, reduced) == ("float32", "bfloat16")
