"""The replay server as a real process on loopback, and the requests the VLM backend is tested with."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass

import httpx
import pytest

from reoi.stack import free_port
from services.verifier.backends.openai_vlm import OpenAIVLMBackend
from shared.settings import REPO_ROOT, Settings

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
