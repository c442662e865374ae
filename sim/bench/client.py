"""The system under test, as the benchmark sees it: four async calls.

    select(SelectRequest-shaped dict) -> SelectResponse     the gateway's POST /v1/select
    reimagine(dict) -> ReimagineResponse                    the gateway's POST /v1/reimagine
    rollout(RolloutRequest) -> RolloutResponse              the world model (trust-region fallback)
    verify(VerifyRequest) -> VerifyResponse                 the verifier (the oracle's judge)

`HttpSystem` talks to a running gateway (and, for rollout/verify, to the world-model and verifier
URLs); `LocalSystem` runs the gateway's public app (`gateway.app.create_app`) on
`gateway.local.LocalStages` in this process, called through httpx's ASGI transport (no sockets).
`select` raises `ModeUnsupported` when the gateway rejects the request's mode (422 / validation).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any, Protocol

from shared.contracts import (
    ReimagineResponse, RolloutRequest, RolloutResponse, SelectResponse, VerifyRequest, VerifyResponse,
)
from shared.settings import Settings

TIMEOUT_S = 600.0


class ModeUnsupported(RuntimeError):
    """The gateway does not accept this /v1/select mode."""


class System(Protocol):
    name: str

    async def select(self, body: dict[str, Any]) -> SelectResponse: ...

    async def reimagine(self, body: dict[str, Any]) -> ReimagineResponse: ...

    async def rollout(self, request: RolloutRequest) -> RolloutResponse: ...

    async def verify(self, request: VerifyRequest) -> VerifyResponse: ...

    async def aclose(self) -> None: ...


class HttpSystem:
    name = "http"

    def __init__(self, gateway_url: str, world_model_url: str, verifier_url: str, api_key: str | None = None,
                 service_token: str | None = None):
        """`api_key`: a robot key for the gateway; `service_token`: for the direct rollout/verify calls."""
        import httpx

        self.http = httpx.AsyncClient(timeout=TIMEOUT_S, trust_env=False)
        self._auth = {"gateway": api_key, "world_model": service_token, "verifier": service_token}
        self.urls = {"gateway": gateway_url.rstrip("/"), "world_model": world_model_url.rstrip("/"),
                     "verifier": verifier_url.rstrip("/")}

    async def _post(self, service: str, path: str, body: dict[str, Any]):
        response = await self.http.post(self.urls[service] + path, json=body, headers=self._headers(service))
        if response.status_code != 200:
            raise RuntimeError(f"{service} {path} answered {response.status_code}: {response.text[:400]}")
        return response.json()

    async def select(self, body: dict[str, Any]) -> SelectResponse:
        return await gateway_select(self.http, self.urls["gateway"], body, self._headers("gateway"))

    def _headers(self, service: str) -> dict[str, str]:
        credential = self._auth[service]
        return {"Authorization": f"Bearer {credential}"} if credential else {}

    async def reimagine(self, body: dict[str, Any]) -> ReimagineResponse:
        return ReimagineResponse.model_validate(await self._post("gateway", "/v1/reimagine", body))

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return RolloutResponse.model_validate(await self._post("world_model", "/v1/rollout", request.model_dump()))

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return VerifyResponse.model_validate(await self._post("verifier", "/v1/verify", request.model_dump()))

    async def aclose(self) -> None:
        await self.http.aclose()


async def gateway_select(http, base_url: str, body: dict[str, Any], headers: dict[str, str] | None = None) -> SelectResponse:
    """POST /v1/select; a 422 naming `mode` -> ModeUnsupported, any other non-200 -> RuntimeError."""
    response = await http.post(base_url + "/v1/select", json=body, headers=headers)
    if response.status_code == 422 and "mode" in response.text:
        raise ModeUnsupported(response.text[:300])
    if response.status_code != 200:
        raise RuntimeError(f"gateway /v1/select answered {response.status_code}: {response.text[:400]}")
    return SelectResponse.model_validate(response.json())


class LocalSystem:
    name = "in-process"

    def __init__(self, settings: Settings | None = None, stages=None):
        """`stages`: a gateway.local.LocalStages (or subclass) to run on; default one on these settings."""
        import httpx

        from gateway.app import create_app
        from gateway.local import LocalStages
        from shared.auth import write_ephemeral

        # credentials of this run's own (the gateway app authenticates its robots even in process): a private
        # temp folder, the clear key only in memory
        self._secrets = Path(tempfile.mkdtemp(prefix="reoi-bench-secrets-"))
        keys, token, key = write_ephemeral(self._secrets, "bench")
        headers = {"Authorization": f"Bearer {key}"}
        self.settings = (settings or Settings()).model_copy(update={"api_keys_file": keys, "service_token_file": token})
        self.stages = stages if stages is not None else LocalStages(self.settings)
        self.app = create_app(self.settings, stages=self.stages)
        self.http = httpx.AsyncClient(transport=httpx.ASGITransport(app=self.app), base_url="http://gateway",
                                      timeout=TIMEOUT_S, headers=headers)

    async def select(self, body: dict[str, Any]) -> SelectResponse:
        return await gateway_select(self.http, "", body)

    async def reimagine(self, body: dict[str, Any]) -> ReimagineResponse:
        response = await self.http.post("/v1/reimagine", json=body)
        if response.status_code != 200:
            raise RuntimeError(f"gateway /v1/reimagine answered {response.status_code}: {response.text[:400]}")
        return ReimagineResponse.model_validate(response.json())

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self.stages.rollout(request)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self.stages.verify(request)

    async def aclose(self) -> None:
        await self.http.aclose()
        self.stages.close()
        shutil.rmtree(self._secrets, ignore_errors=True)
