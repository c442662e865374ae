"""The system under test, as the benchmark sees it: four async calls.

    select(SelectRequest-shaped dict) -> SelectResponse     the gateway's POST /v1/select
    reimagine(dict) -> ReimagineResponse                    the gateway's POST /v1/reimagine
    rollout(RolloutRequest) -> RolloutResponse              the world model (trust-region fallback)
    verify(VerifyRequest) -> VerifyResponse                 the verifier (the oracle's judge)

`HttpSystem` talks to a running gateway (and, for rollout/verify, to the world-model and verifier
URLs); `LocalSystem` runs `gateway.flow.ReoiFlow` on `reoi.inprocess.LocalStages` in this process.
`select` raises `ModeUnsupported` when the gateway rejects the request's mode (422 / validation).
"""

from __future__ import annotations

from typing import Any, Protocol

from pydantic import ValidationError

from shared.contracts import (
    ReimagineRequest, ReimagineResponse, RolloutRequest, RolloutResponse, SelectRequest, SelectResponse,
    VerifyRequest, VerifyResponse,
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
        response = await self.http.post(self.urls["gateway"] + "/v1/select", json=body, headers=self._headers("gateway"))
        if response.status_code == 422 and "mode" in response.text:
            raise ModeUnsupported(response.text[:300])
        if response.status_code != 200:
            raise RuntimeError(f"gateway /v1/select answered {response.status_code}: {response.text[:400]}")
        return SelectResponse.model_validate(response.json())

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


class LocalSystem:
    name = "in-process"

    def __init__(self, settings: Settings | None = None):
        from gateway.flow import ReoiFlow
        from reoi.inprocess import LocalStages

        self.settings = settings or Settings()
        self.stages = LocalStages(self.settings)
        self.flow = ReoiFlow(self.stages, self.settings)

    async def select(self, body: dict[str, Any]) -> SelectResponse:
        try:
            request = SelectRequest.model_validate(body)
        except ValidationError as exc:
            if any(err["loc"][:1] == ("mode",) for err in exc.errors()):
                raise ModeUnsupported(str(exc)) from exc
            raise
        return await self.flow.select(request)

    async def reimagine(self, body: dict[str, Any]) -> ReimagineResponse:
        return await self.flow.reimagine(ReimagineRequest.model_validate(body))

    async def rollout(self, request: RolloutRequest) -> RolloutResponse:
        return await self.stages.rollout(request)

    async def verify(self, request: VerifyRequest) -> VerifyResponse:
        return await self.stages.verify(request)

    async def aclose(self) -> None:
        self.stages.close()
