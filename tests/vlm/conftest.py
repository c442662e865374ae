"""The replay server as a real process on loopback, and the requests the VLM backend is tested with."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass

import httpx
import numpy as np
import pytest

from reoi.stack import free_port
from services.verifier.backends.openai_vlm import OpenAIVLMBackend
from shared.contracts import DistractorRequest, Instance, VerifyRequest
from shared.settings import REPO_ROOT, Settings
from shared.tensors import encode_array, encode_png

API_KEY = "sk-test-0123456789abcdef-never-logged"
MODEL = "gpt-4o-2024-08-06"
START_TIMEOUT_S = 20.0


@dataclass
class Replay:
    """Handle on the running replay server (see tests/vlm/replay_server.py for its control API)."""

    root: str  # http://127.0.0.1:PORT

    @property
    def base_url(self) -> str:
        return f"{self.root}/v1"

    def queue(self, *names: str) -> None:
        httpx.post(f"{self.root}/_replay/queue", json={"names": list(names)}).raise_for_status()

    def requests(self) -> list[dict]:
        return httpx.get(f"{self.root}/_replay/requests").json()

    def reset(self) -> None:
        httpx.post(f"{self.root}/_replay/reset").raise_for_status()


def _wait_until_healthy(proc: subprocess.Popen, root: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{root}/_replay/health", timeout=0.5).status_code == 200:
                return
        except httpx.TransportError:
            pass
        try:  # the wait between polls, which also notices a server that died at start
            proc.wait(timeout=0.05)
            raise RuntimeError(f"replay server exited with {proc.returncode}: {proc.stderr.read().decode()[-2000:]}")
        except subprocess.TimeoutExpired:
            pass
    raise RuntimeError(f"replay server not healthy after {START_TIMEOUT_S} s")


@pytest.fixture(scope="session")
def replay_server():
    port = free_port()
    cmd = [sys.executable, "-m", "uvicorn", "tests.vlm.replay_server:create_app", "--factory",
           "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"]
    proc = subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ))
    try:
        _wait_until_healthy(proc, f"http://127.0.0.1:{port}")
        yield Replay(f"http://127.0.0.1:{port}")
    finally:
        proc.terminate()
        proc.wait(timeout=10)


@pytest.fixture()
def replay(replay_server):
    replay_server.reset()
    yield replay_server


def vlm_settings(replay: Replay, **overrides) -> Settings:
    values = dict(verifier_backend="openai", vlm_base_url=replay.base_url, vlm_model=MODEL, vlm_api_key=API_KEY,
                  vlm_timeout_s=2.0, vlm_max_retries=2, vlm_backoff_s=0.01)
    return Settings(**{**values, **overrides})


@pytest.fixture()
def backend(replay):
    vlm = OpenAIVLMBackend.from_settings(vlm_settings(replay))
    yield vlm
    vlm.close()


# ---- requests -------------------------------------------------------------------------------------

# id -> (label, bbox); 9 is the target: a VLM naming it must not get the pepper inpainted away
INSTANCES = {1: ("robot", (0, 0, 16, 12)), 2: ("object", (4, 40, 12, 48)), 5: ("object", (20, 44, 28, 52)),
             8: ("object", (44, 40, 52, 48)), 9: ("target", (30, 30, 36, 36))}


def scene_frame(seed: int = 0) -> np.ndarray:
    """64,64,3 uint8: a white table with one coloured square per instance."""
    rng = np.random.default_rng(seed)
    frame = np.full((64, 64, 3), 235, np.uint8)
    for x0, y0, x1, y1 in (bbox for _, bbox in INSTANCES.values()):
        frame[y0:y1, x0:x1] = rng.integers(0, 200, 3)
    return frame


def distractor_request(with_overlay: bool = True) -> DistractorRequest:
    frame0 = scene_frame()
    id_map = np.zeros((64, 64), np.int32)
    instances = []
    for iid, (label, (x0, y0, x1, y1)) in INSTANCES.items():
        id_map[y0:y1, x0:x1] = iid
        instances.append(Instance(id=iid, label=label, name=label, score=0.9, bbox=[x0, y0, x1, y1],
                                  area=(x1 - x0) * (y1 - y0)))
    overlay = np.repeat(np.repeat(frame0, 4, axis=0), 4, axis=1)
    overlay[::32] = 0  # anything that tells it apart from an upscaled frame 0
    return DistractorRequest(
        frame0=encode_array(frame0), frame_k=encode_array(np.full_like(frame0, 235)), id_map=encode_array(id_map),
        instances=instances, overlay=encode_png(overlay) if with_overlay else None, k=5,
    )


def verify_request(plans: int = 3, steps: int = 6) -> VerifyRequest:
    """Plan k, step t is a frame of grey level 10 * (k * steps + t) + 5: each one recognisable."""
    values = 10 * np.arange(plans * steps).reshape(plans, steps) + 5
    frames = np.broadcast_to(values[:, :, None, None, None], (plans, steps, 64, 64, 3)).astype(np.uint8)
    return VerifyRequest(
        instruction="Pick up the green pepper and put it in the pan without touching anything else.",
        frames=encode_array(frames), id_maps=encode_array(np.zeros((plans, steps, 64, 64), np.int32)),
        instances=[[[] for _ in range(steps)] for _ in range(plans)],
        depth=encode_array(np.ones((plans, steps, 64, 64), np.float32)),
    )
