"""A client for robot controllers: `Client` (blocking) and `AsyncClient` over the gateway's REST API.

    with Client("http://127.0.0.1:8000") as client:
        selection = client.select(observation=rgb, plans=plans, instruction="...", mode="reoi")
        if selection.execute:
            robot.run(plans[selection.selected])

`observation` is an h,w,3 uint8 RGB array of the robot's camera, of any size (the gateway fits it to the
spec's H x W once, by crop or letterbox, and answers distractor boxes in the robot's pixels), and `plans` a
K,T,A float array in the spec's action space. Before the first request the client reads the gateway's
`GET /v1/info` and checks every request against its spec (an RGB uint8 frame, K, T, A, per-axis bounds),
so a mismatch is a `ClientError` naming the field before anything is sent. 429 and 503 answers are retried after their `Retry-After` (else a
doubling backoff), at most `retries` times. Every error names the request id (the X-Request-ID the
client sends), so it can be found in the gateway's log and decision record.
"""

from __future__ import annotations

import asyncio
import time
import uuid
from typing import Any

import httpx
import numpy as np

from shared.contracts import DistractorOut, PlanResult, SelectResponse, ServiceInfo, SpecInfo
from shared.logs import REQUEST_ID_HEADER
from shared.tensors import encode_png

RETRY_STATUSES = (429, 503)


class ClientError(RuntimeError):
    """A request that failed or was refused; `request_id` finds it in the gateway's logs."""

    def __init__(self, message: str, request_id: str | None, status: int | None = None, field: str | None = None,
                 body: Any = None):
        super().__init__(f"{message} (request {request_id})")
        self.request_id, self.status, self.field, self.body = request_id, status, field, body


class Selection(SelectResponse):
    """The gateway's answer to /v1/select: `decision`, `selected`, per-plan verdicts, timings, `request_id`."""

    @property
    def execute(self) -> bool:
        return self.decision == "execute" and self.selected is not None

    @property
    def verdicts(self) -> list[PlanResult]:
        return sorted(self.plans, key=lambda p: p.index)


def check_request(spec: SpecInfo, observation: np.ndarray, plans: np.ndarray, request_id: str) -> None:
    """observation H,W,3 uint8 and plans K,T,A against the gateway's spec; ClientError naming the field."""
    def bad(field: str, message: str) -> ClientError:
        return ClientError(f"{field}: {message} (spec {spec.name!r}, from GET /v1/info)", request_id, field=field)

    if observation.dtype != np.uint8 or observation.ndim != 3 or observation.shape[2] != 3 or 0 in observation.shape:
        raise bad("observation", f"need an h x w x 3 uint8 RGB array (any size: the gateway fits it to "
                  f"{spec.image.height}x{spec.image.width}), got {observation.dtype} {tuple(observation.shape)}")
    action = spec.action
    if plans.ndim != 3 or plans.shape[2] != action.dim:
        raise bad("plans", f"need K,T,{action.dim} ({', '.join(action.names)}), got shape {tuple(plans.shape)}")
    k, t = plans.shape[:2]
    if not 1 <= k <= spec.plans.max_plans or not 1 <= t <= spec.plans.max_steps:
        raise bad("plans", f"need 1..{spec.plans.max_plans} plans of 1..{spec.plans.max_steps} steps, got {k}x{t}")
    if not np.isfinite(plans).all():
        i, j, a = np.argwhere(~np.isfinite(plans))[0]
        raise bad(f"plans.{i}.{j}.{a}", "is not a finite number")
    low, high = np.asarray(action.low), np.asarray(action.high)
    outside = (plans < low) | (plans > high)
    if outside.any():
        i, j, a = np.argwhere(outside)[0]
        raise bad(f"plans.{i}.{j}.{a}", f"{action.names[a]}={plans[i, j, a]:g} is outside "
                  f"[{low[a]:g}, {high[a]:g}] {action.units[a]}")


def _body(observation: np.ndarray, plans: np.ndarray, instruction: str | None, mode: str,
          proprio: Any, safety_plan: Any, return_frames: bool) -> dict:
    body = {"observation": encode_png(observation), "plans": np.asarray(plans, np.float64).round(6).tolist(),
            "mode": mode, "return_frames": return_frames}
    if instruction is not None:
        body["instruction"] = instruction
    if proprio is not None:
        body["proprio"] = np.asarray(proprio, np.float64).tolist()
    if safety_plan is not None:
        body["safety_plan"] = np.asarray(safety_plan, np.float64).tolist()
    return body


def _retry_after(response: httpx.Response, attempt: int, backoff_s: float, max_wait_s: float) -> float:
    header = response.headers.get("retry-after")
    try:
        wait = float(header) if header is not None else backoff_s * 2 ** attempt
    except ValueError:       # an HTTP date: not worth parsing for a robot loop; back off instead
        wait = backoff_s * 2 ** attempt
    return max(0.0, min(wait, max_wait_s))


def _error(response: httpx.Response, request_id: str, path: str) -> ClientError:
    try:
        body = response.json()
    except ValueError:
        body = response.text[:300]
    detail = body.get("detail") if isinstance(body, dict) else None
    field = detail[0].get("field") if isinstance(detail, list) and detail and isinstance(detail[0], dict) else None
    summary = body.get("error") if isinstance(body, dict) else body
    if isinstance(detail, list) and detail and isinstance(detail[0], dict):
        summary = f"{summary}: " + "; ".join(f"{d.get('field')}: {d.get('message')}" for d in detail[:5])
    rid = response.headers.get(REQUEST_ID_HEADER, request_id)
    return ClientError(f"{path} answered {response.status_code}: {summary}", rid, response.status_code, field, body)


class _Base:
    def __init__(self, url: str, api_key: str | None, timeout: float, retries: int, backoff_s: float,
                 max_retry_wait_s: float):
        self.url = url.rstrip("/")
        self.headers = {"authorization": f"Bearer {api_key}"} if api_key else {}
        self.timeout, self.retries, self.backoff_s, self.max_retry_wait_s = timeout, retries, backoff_s, max_retry_wait_s
        self._info: ServiceInfo | None = None

    def _prepare(self, observation, plans, instruction, mode, proprio, safety_plan, return_frames, validate):
        request_id = uuid.uuid4().hex
        observation, plans = np.asarray(observation), np.asarray(plans, np.float64)
        if validate:
            check_request(self._info.spec, observation, plans, request_id)
        return request_id, _body(observation, plans, instruction, mode, proprio, safety_plan, return_frames)

    def _headers(self, request_id: str) -> dict:
        return {**self.headers, REQUEST_ID_HEADER: request_id}


class Client(_Base):
    """Blocking client of a gateway at `url`. `http`: an httpx.Client to use instead (e.g. FastAPI's TestClient)."""

    def __init__(self, url: str, api_key: str | None = None, timeout: float = 60.0, retries: int = 3,
                 backoff_s: float = 0.5, max_retry_wait_s: float = 30.0, http: httpx.Client | None = None):
        super().__init__(url, api_key, timeout, retries, backoff_s, max_retry_wait_s)
        self._own = http is None
        self.http = http or httpx.Client(timeout=timeout, trust_env=False)

    def _request(self, method: str, path: str, request_id: str, **kwargs) -> httpx.Response:
        for attempt in range(self.retries + 1):
            try:
                response = self.http.request(method, self.url + path, headers=self._headers(request_id), **kwargs)
            except httpx.HTTPError as exc:
                raise ClientError(f"{method} {path} failed: {type(exc).__name__}: {exc}", request_id) from exc
            if response.status_code not in RETRY_STATUSES or attempt == self.retries:
                break
            time.sleep(_retry_after(response, attempt, self.backoff_s, self.max_retry_wait_s))
        if response.status_code >= 400:
            raise _error(response, request_id, path)
        return response

    def info(self, refresh: bool = False) -> ServiceInfo:
        """The gateway's GET /v1/info (kept after the first call)."""
        if self._info is None or refresh:
            self._info = ServiceInfo.model_validate(self._request("GET", "/v1/info", uuid.uuid4().hex).json())
        return self._info

    def select(self, observation: np.ndarray, plans: np.ndarray, instruction: str | None = None, mode: str = "reoi",
               proprio: Any = None, safety_plan: Any = None, return_frames: bool = False,
               validate: bool = True) -> Selection:
        """Which of the K plans to execute (or escalate). observation: h,w,3 uint8 RGB; plans: K,T,A float."""
        if validate:
            self.info()
        request_id, body = self._prepare(observation, plans, instruction, mode, proprio, safety_plan, return_frames,
                                         validate)
        return Selection.model_validate(self._request("POST", "/v1/select", request_id, json=body).json())

    def close(self) -> None:
        if self._own:
            self.http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncClient(_Base):
    """asyncio client of a gateway at `url`; `http`: an httpx.AsyncClient to use instead (e.g. ASGI transport)."""

    def __init__(self, url: str, api_key: str | None = None, timeout: float = 60.0, retries: int = 3,
                 backoff_s: float = 0.5, max_retry_wait_s: float = 30.0, http: httpx.AsyncClient | None = None):
        super().__init__(url, api_key, timeout, retries, backoff_s, max_retry_wait_s)
        self._own = http is None
        self.http = http or httpx.AsyncClient(timeout=timeout, trust_env=False)

    async def _request(self, method: str, path: str, request_id: str, **kwargs) -> httpx.Response:
        for attempt in range(self.retries + 1):
            try:
                response = await self.http.request(method, self.url + path, headers=self._headers(request_id),
                                                   **kwargs)
            except httpx.HTTPError as exc:
                raise ClientError(f"{method} {path} failed: {type(exc).__name__}: {exc}", request_id) from exc
            if response.status_code not in RETRY_STATUSES or attempt == self.retries:
                break
            await asyncio.sleep(_retry_after(response, attempt, self.backoff_s, self.max_retry_wait_s))
        if response.status_code >= 400:
            raise _error(response, request_id, path)
        return response

    async def info(self, refresh: bool = False) -> ServiceInfo:
        if self._info is None or refresh:
            answer = await self._request("GET", "/v1/info", uuid.uuid4().hex)
            self._info = ServiceInfo.model_validate(answer.json())
        return self._info

    async def select(self, observation: np.ndarray, plans: np.ndarray, instruction: str | None = None,
                     mode: str = "reoi", proprio: Any = None, safety_plan: Any = None, return_frames: bool = False,
                     validate: bool = True) -> Selection:
        if validate:
            await self.info()
        request_id, body = self._prepare(observation, plans, instruction, mode, proprio, safety_plan, return_frames,
                                         validate)
        answer = await self._request("POST", "/v1/select", request_id, json=body)
        return Selection.model_validate(answer.json())

    async def aclose(self) -> None:
        if self._own:
            await self.http.aclose()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()


__all__ = ["AsyncClient", "Client", "ClientError", "DistractorOut", "PlanResult", "Selection", "check_request"]
