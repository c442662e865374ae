"""The HTTP side of the openai backend: retries, timeouts, headers, the key never shown, and the
service around it (readyz, a failed VLM call is a 5xx the gateway's client turns into StageError)."""

from __future__ import annotations

import asyncio
import logging
import threading

import httpx
import pytest
from fastapi.testclient import TestClient

from reoi.stack import free_port
from services.verifier.app import create_app
from services.verifier.backends.openai_vlm import OpenAIVLMBackend
from services.verifier.serving import VerifierServing
from services.verifier.vlm_client import ChatClient, VLMError, retry_after_s
from shared.client import ServiceClient, StageError
from shared.contracts import DistractorResponse
from shared.logs import set_request_id
from shared.settings import Settings
from tests.auth_fixtures import SERVICE_HEADERS, SERVICE_TOKEN
from tests.vlm.conftest import API_KEY, MODEL, vlm_settings
from tests.vlm.scene import distractor_request

KEY_TAIL = API_KEY[-12:]  # a piece of the key: not even part of it may show


def backend_with(replay, waits: list[float], **client_args) -> OpenAIVLMBackend:
    args = dict(api_key=Settings(vlm_api_key=API_KEY).vlm_api_key, timeout_s=2.0, max_retries=2, backoff_s=0.01)
    client = ChatClient(replay.base_url, **{**args, **client_args}, sleep=waits.append)
    return OpenAIVLMBackend(client, MODEL)


def test_429_is_retried_after_the_servers_retry_after(replay):
    waits: list[float] = []
    replay.queue("rate_limited", "distractor_clean")
    response = VerifierServing(backend_with(replay, waits)).identify_distractors(distractor_request())
    assert response.distractor_ids == [2, 5]
    assert waits == [0.05] and len(replay.requests()) == 2


def test_5xx_is_retried_with_exponential_backoff_then_raises(replay):
    waits: list[float] = []
    replay.queue("server_unavailable", "server_unavailable", "server_unavailable")
    with pytest.raises(VLMError, match="failed after 3 attempts: status 503"):
        VerifierServing(backend_with(replay, waits, backoff_s=0.5)).identify_distractors(distractor_request())
    assert waits == [0.5, 1.0] and len(replay.requests()) == 3


def test_a_timeout_raises_at_once(replay):
    waits: list[float] = []
    replay.queue("slow_answer")
    with pytest.raises(VLMError, match="timed out"):
        VerifierServing(backend_with(replay, waits, timeout_s=0.3)).identify_distractors(distractor_request())
    assert waits == [] and len(replay.requests()) == 1


def test_an_unreachable_server_is_retried_then_raises():
    waits: list[float] = []
    client = ChatClient(f"http://127.0.0.1:{free_port()}/v1", None, 1.0, 2, 0.01, sleep=waits.append)
    with pytest.raises(VLMError, match="failed after 3 attempts: ConnectError"):
        client.complete({"model": MODEL, "messages": []})
    assert waits == [0.01, 0.02]


def test_retry_after_forms():
    assert retry_after_s("2") == 2.0 and retry_after_s(None) is None and retry_after_s("soon") is None
    assert retry_after_s("Wed, 21 Oct 2015 07:28:00 GMT") == 0.0  # a date in the past: no wait


def test_headers_carry_the_request_id_and_the_key_which_no_log_shows(replay, caplog):
    caplog.set_level(logging.DEBUG)
    vlm = OpenAIVLMBackend.from_settings(vlm_settings(replay))
    replay.queue("rate_limited", "distractor_clean", "server_unavailable", "server_unavailable", "server_unavailable")
    token = set_request_id("rid-vlm-0001")
    try:
        VerifierServing(vlm).identify_distractors(distractor_request())
        with pytest.raises(VLMError) as failed:
            VerifierServing(vlm).identify_distractors(distractor_request())
    finally:
        vlm.close()
    headers = [r["headers"] for r in replay.requests()]
    assert [h["x-request-id"] for h in headers] == ["rid-vlm-0001"] * 5
    assert all(h["authorization"] == f"Bearer {API_KEY}" for h in headers)
    assert caplog.records, "the backend logs its calls"
    shown = [caplog.text, str(failed.value), repr(vlm.client), repr(vlm_settings(replay))]
    assert not any(KEY_TAIL in text for text in shown)


def test_no_key_no_authorization_header(replay):
    vlm = OpenAIVLMBackend.from_settings(vlm_settings(replay, vlm_api_key=None))
    replay.queue("distractor_clean")
    VerifierServing(vlm).identify_distractors(distractor_request())
    assert "authorization" not in replay.requests()[0]["headers"]


def _loaded(client: TestClient) -> dict:
    for thread in threading.enumerate():  # the lifespan loads the backend in a thread of this name
        if thread.name == "verifier-load":
            thread.join(timeout=10)
    return client.get("/readyz").json()


def test_readyz_names_the_backend_and_model_not_the_key(replay):
    with TestClient(create_app(vlm_settings(replay)), headers=SERVICE_HEADERS) as client:
        ready = _loaded(client)
        assert (ready["ready"], ready["backend"], ready["model"]) == (True, "openai", MODEL)
        assert KEY_TAIL not in client.get("/readyz").text
        replay.queue("distractor_missing_patches")
        r = client.post("/v1/distractors", json=distractor_request().model_dump(), headers={"X-Request-ID": "rid-http"})
        assert r.status_code == 200 and r.json()["distractor_ids"] == [2, 8]
        assert replay.requests()[0]["headers"]["x-request-id"] == "rid-http"


def test_readyz_names_the_missing_env_var(replay):
    with TestClient(create_app(vlm_settings(replay, vlm_model=None))) as client:
        ready = _loaded(client)
        assert ready["ready"] is False and "REOI_VLM_MODEL" in ready["error"]


def test_a_failed_vlm_call_is_a_stage_error_for_the_gateway(replay):
    """The verifier answers 504 (never a verdict), which the gateway's client raises as StageError."""
    app = create_app(vlm_settings(replay))
    app.state.backend = OpenAIVLMBackend.from_settings(vlm_settings(replay, vlm_timeout_s=0.3))
    replay.queue("slow_answer")
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)

    async def call() -> DistractorResponse:
        client = ServiceClient("verifier", "http://verifier", timeout_s=5.0, transport=transport, token=SERVICE_TOKEN)
        return await client.post("/v1/distractors", distractor_request(), DistractorResponse)

    with pytest.raises(StageError) as failed:
        asyncio.run(call())
    assert (failed.value.status, failed.value.stage) == (504, "verifier")
    assert "timed out" in failed.value.message and KEY_TAIL not in failed.value.message


def test_an_exhausted_retry_budget_answers_502_naming_the_vlm(replay):
    with TestClient(create_app(vlm_settings(replay, vlm_max_retries=1)), headers=SERVICE_HEADERS) as client:
        _loaded(client)
        replay.queue("server_unavailable", "server_unavailable")
        r = client.post("/v1/distractors", json=distractor_request().model_dump())
    assert r.status_code == 502 and "failed after 2 attempts: status 503" in r.json()["detail"]
