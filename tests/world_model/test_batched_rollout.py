"""Rollouts of several requests in one batch (EmbeddedWorldModel.rollout_batch, the service's dynamic batching)
answer what each request gets alone, sub-steps included; and the embedded backends keep to their torch device."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from services.world_model.backends.embedded import EmbeddedWorldModel  # noqa: E402
from shared.constants import IMAGE_SIZE  # noqa: E402
from shared.settings import Settings  # noqa: E402


@pytest.fixture(scope="module")
def backend():
    return EmbeddedWorldModel(Settings().world_model_checkpoint, substep_m=0.12)


def request(seed: int, k: int, t: int, reach: float):
    """An observation, K plans of T steps around a start waypoint moving up to `reach` m a step, and the proprio."""
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 256, (1, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    start = np.array([0.0, 0.0, 0.25, 0.0], np.float32)
    steps = rng.uniform(-reach, reach, (k, t, 3)).astype(np.float32)
    plans = np.concatenate([start[:3] + np.cumsum(steps, 1), rng.integers(0, 2, (k, t, 1))], -1).astype(np.float32)
    plans[..., 2] = np.clip(plans[..., 2], 0.05, 0.45)
    return obs, plans, start


def test_a_batch_of_requests_answers_as_each_alone(backend):
    from services.world_model.model.substeps import substep_counts

    near, far = request(1, 8, 4, 0.03), request(2, 9, 4, 0.2)  # short moves (one pass) and long (sub-steps)
    start = torch.from_numpy(near[2])[None]
    assert substep_counts(torch.from_numpy(near[1]), start.expand(8, -1), 0.12) != \
        substep_counts(torch.from_numpy(far[1]), start.expand(9, -1), 0.12), "the two need different sub-steps"
    alone = [backend.rollout(*near), backend.rollout(*far), backend.rollout(*near)]
    together = backend.rollout_batch([near, far, near])
    for one, both in zip(alone, together):  # bit for bit (batches of >= 8 plans: serving.MERGE_FLOOR_PLANS)
        for key in ("frames", "latents", "obs_latent"):
            np.testing.assert_array_equal(one[key], both[key])


def test_requests_without_proprio_share_no_rollout(backend):
    """Without proprio the start is estimated per row, and whether those rows come out the same at another batch size
    depends on the CPU's kernels (on the AMX machine of session 9 they moved by a grey level; on an AVX-512 EPYC they
    do not), so such requests never share a rollout; with proprio they do, bit for bit."""
    obs, plans, start = request(3, 16, 3, 0.03)
    assert backend.batch_key(obs, plans[:8], None) != backend.batch_key(obs, plans[8:], None)
    assert backend.batch_key(obs, plans[:8], start) == backend.batch_key(obs, plans[8:], start)
    together = np.concatenate([backend.rollout(obs, plans[:8], start)["frames"], backend.rollout(obs, plans[8:], start)["frames"]])
    assert np.array_equal(backend.rollout(obs, plans, start)["frames"], together)


def test_requests_that_cannot_share_a_rollout_are_refused_together(backend):
    a, b = request(1, 2, 4, 0.03), request(2, 2, 5, 0.03)
    assert backend.batch_key(*a) != backend.batch_key(*b)
    with pytest.raises(ValueError, match="batch_key"):
        backend.rollout_batch([a, b])


def test_the_world_model_runs_on_the_configured_device(backend):
    from services.torch_device import upload
    from services.world_model.model.runtime import WorldModelRuntime

    assert backend.device == torch.device("cpu") and {p.device.type for p in backend.runtime.model.parameters()} == {"cpu"}
    # on the meta device (no data): every module and every tensor of a rollout stays on it until the one copy home
    meta = WorldModelRuntime(type(backend.runtime.model)(backend.runtime.cfg), device="meta")
    assert {p.device.type for p in meta.model.parameters()} | {b.device.type for b in meta.model.buffers()} == {"meta"}
    obs, plans, start = request(1, 2, 3, 0.03)
    x = upload(obs[None].repeat(2, 0), meta.device).movedim(-1, -3).float()
    with torch.inference_mode():
        out = meta.model.rollout(x, upload(np.stack([start, start]), meta.device), upload(plans, meta.device))
    assert {v.device.type for v in out.values()} == {"meta"}
    assert out["frames"].shape == (2, 3, IMAGE_SIZE, IMAGE_SIZE, 3)


def test_the_settings_device_reaches_both_embedded_backends(monkeypatch):
    from services.depth import backends as depth_backends
    from services.depth.backends import embedded as depth_embedded
    from services.world_model import backends as wm_backends
    from services.world_model.backends import embedded as wm_embedded

    seen = {}

    def recorder(name):
        def init(self, *args, **kwargs):  # the backend's from_settings runs; the constructor only records
            seen[name] = kwargs
        return init

    monkeypatch.setattr(wm_embedded.EmbeddedWorldModel, "__init__", recorder("world_model"))
    monkeypatch.setattr(depth_embedded.EmbeddedDepth, "__init__", recorder("depth"))
    settings = Settings(torch_device="cuda:1")
    wm_backends.load_backend(settings)
    depth_backends.load_backend(settings)
    assert seen["world_model"]["device"] == "cuda:1" and seen["depth"]["device"] == "cuda:1"


def test_the_depth_network_runs_on_the_configured_device():
    from services.depth.backends.embedded import EmbeddedDepth
    from services.torch_device import upload

    depth = EmbeddedDepth(Settings().depth_checkpoint, device="cpu")
    assert {p.device.type for p in depth.net.parameters()} == {"cpu"}
    images = np.zeros((2, depth.image_size, depth.image_size, 3), np.uint8)
    assert depth.estimate(images).shape == (2, depth.image_size, depth.image_size)
    net = depth.net.to("meta")
    with torch.inference_mode():
        out = net.predict(upload(images, torch.device("meta")))
    assert out.device.type == "meta" and out.shape == (2, depth.image_size, depth.image_size)


def test_chunked_decoding_and_depth_give_the_same_numbers(backend):
    from services.depth.backends.embedded import EmbeddedDepth

    model = backend.runtime.model
    latents = torch.randn(5, 20, model.cfg.num_patches, model.cfg.latent_dim, generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        whole, chunked = model.decode(latents), model.decode_in_chunks(latents, 32)  # 100 frames in 34, 33, 33
    assert torch.equal(whole, chunked)
    images = np.random.default_rng(0).integers(0, 256, (70, IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
    at_once = EmbeddedDepth(Settings().depth_checkpoint, chunk=0).estimate(images)
    np.testing.assert_array_equal(EmbeddedDepth(Settings().depth_checkpoint, chunk=16).estimate(images), at_once)


def test_every_torch_call_comes_home_in_one_copy(backend, monkeypatch):
    """GPU-ready: a rollout, an encoder pass and a depth pass each bring their outputs to the host through one
    services.torch_device.to_host (one synchronize on CUDA), never tensor by tensor."""
    import services.torch_device as torch_device
    import services.world_model.model.runtime as runtime
    from services.depth.backends.embedded import EmbeddedDepth

    calls = []
    real = torch_device.to_host

    def counting(tensors):
        calls.append(sorted(tensors))
        return real(tensors)

    monkeypatch.setattr(torch_device, "to_host", counting)
    monkeypatch.setattr(runtime, "to_host", counting)
    obs, plans, start = request(3, 8, 3, 0.2)
    out = backend.rollout(obs, plans, start)
    assert len(calls) == 1 and {"frames", "latents", "obs_latent"} <= set(calls[0]) and out["frames"].shape[:2] == (8, 3)
    backend.encode_patches(obs)
    depth = EmbeddedDepth(Settings().depth_checkpoint, chunk=16)
    depth.estimate(np.zeros((40, depth.image_size, depth.image_size, 3), np.uint8))  # three passes, one copy
    assert len(calls) == 3
