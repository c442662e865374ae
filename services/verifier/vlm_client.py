"""`ChatClient`: POST `{base_url}/chat/completions` to any OpenAI-compatible server (OpenAI, vLLM, Ollama).

Retries are bounded: a 429, a 5xx or a failed connection is tried again up to `max_retries` times,
waiting `backoff_s * 2**retry` seconds, or the server's `Retry-After` when it sends one (both capped
at MAX_WAIT_S). A read timeout is not retried: the server holds the request and is still generating,
and a second attempt would only double the caller's wait. Any other 4xx raises `VLMRejected` at once
(the caller may adapt the request, e.g. drop `response_format`); every final failure raises `VLMError`.
VLMError is an HTTPException, so the verifier's routes answer 502 (504 for a timeout) with the reason
as `detail` (as shared.service's 503 does) and the gateway escalates -- a failed call is never a verdict.

The current request id travels as `X-Request-ID`. The API key is only ever the `Authorization: Bearer`
header of a request: it is not stored as plain text, logged, or put into an error message.
"""

from __future__ import annotations

import email.utils
import logging
import time
from typing import Any, Callable

import httpx
from pydantic import SecretStr
from starlette.exceptions import HTTPException

from shared.logs import REQUEST_ID_HEADER, current_request_id

MAX_WAIT_S = 30.0  # longest wait between two attempts, whatever Retry-After asks
_RETRY_STATUS = frozenset({429, 500, 502, 503, 504})
_BODY_CHARS = 300  # how much of an error body an exception message quotes

log = logging.getLogger("reoi.verifier.vlm")


class VLMError(HTTPException):
    """The VLM could not be asked, or its reply is unusable: the service answers `status_code` (502, 504)."""

    def __init__(self, message: str, status_code: int = 502):
        super().__init__(status_code=status_code, detail=message)


class VLMRejected(VLMError):
    """The server refused the request with a 4xx other than 429."""

    def __init__(self, status: int, body: str):
        super().__init__(f"the VLM server answered {status}: {body[:_BODY_CHARS]}")
        self.status = status
        self.body = body


def retry_after_s(value: str | None) -> float | None:
    """A `Retry-After` header (seconds or an HTTP date) -> seconds to wait, None if absent or unreadable."""
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def message_text(body: Any) -> str:
    """The text of a chat.completion's first choice ("" for a refusal or an empty message)."""
    try:
        message = body["choices"][0]["message"]
    except (KeyError, IndexError, TypeError):
        raise VLMError(f"the VLM reply is not a chat completion: {str(body)[:_BODY_CHARS]}") from None
    content = message.get("content") if isinstance(message, dict) else None
    if isinstance(content, list):  # some servers answer content parts
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    return content if isinstance(content, str) else ""


class ChatClient:
    """One OpenAI-compatible server. Thread-safe (one httpx.Client); `transport`/`sleep` are for tests."""

    def __init__(
        self, base_url: str, api_key: SecretStr | None, timeout_s: float, max_retries: int, backoff_s: float,
        transport: httpx.BaseTransport | None = None, sleep: Callable[[float], None] = time.sleep,
    ):
        if not base_url.startswith(("http://", "https://")):
            raise ValueError(f"REOI_VLM_BASE_URL must be an http(s) URL, got {base_url!r}")
        if max_retries < 0 or backoff_s < 0 or timeout_s <= 0:
            raise ValueError("timeout_s must be > 0, max_retries and backoff_s >= 0")
        self.url = base_url.rstrip("/") + "/chat/completions"
        self._api_key = api_key
        self.max_retries = max_retries
        self.backoff_s = backoff_s
        self._sleep = sleep
        self._http = httpx.Client(timeout=httpx.Timeout(timeout_s), transport=transport)

    def __repr__(self) -> str:
        return f"ChatClient(url={self.url!r}, key={'set' if self._api_key else 'none'})"

    def _headers(self) -> dict[str, str]:
        headers = {"content-type": "application/json"}
        if (rid := current_request_id()) is not None:
            headers[REQUEST_ID_HEADER] = rid
        if self._api_key is not None and self._api_key.get_secret_value():
            headers["authorization"] = f"Bearer {self._api_key.get_secret_value()}"
        return headers

    def _wait(self, retry: int, response: httpx.Response | None) -> float:
        asked = retry_after_s(response.headers.get("retry-after")) if response is not None else None
        return min(MAX_WAIT_S, asked if asked is not None else self.backoff_s * 2**retry)

    def complete(self, payload: dict) -> str:
        """POST one chat-completion request; the first choice's text. Raises VLMRejected / VLMError."""
        for attempt in range(self.max_retries + 1):
            start = time.perf_counter()
            response: httpx.Response | None = None
            try:
                response = self._http.post(self.url, json=payload, headers=self._headers())
            except httpx.TimeoutException as exc:
                if not isinstance(exc, httpx.ConnectTimeout):
                    raise VLMError(f"the VLM at {self.url} timed out ({type(exc).__name__})", 504) from None
                problem = type(exc).__name__
            except httpx.TransportError as exc:
                problem = f"{type(exc).__name__}: {exc}"
            else:
                elapsed_ms = (time.perf_counter() - start) * 1e3
                log.info("VLM %s answered %d in %.0f ms (attempt %d)", payload.get("model"), response.status_code,
                         elapsed_ms, attempt + 1)
                if response.status_code < 400:
                    try:
                        return message_text(response.json())
                    except ValueError:
                        raise VLMError(f"the VLM reply is not JSON: {response.text[:_BODY_CHARS]!r}") from None
                if response.status_code not in _RETRY_STATUS:
                    raise VLMRejected(response.status_code, response.text)
                problem = f"status {response.status_code}"
            if attempt == self.max_retries:
                break
            wait = self._wait(attempt, response)
            log.warning("VLM call failed (%s); retry %d/%d in %.2f s", problem, attempt + 1, self.max_retries, wait)
            self._sleep(wait)
        raise VLMError(f"the VLM at {self.url} failed after {self.max_retries + 1} attempts: {problem}")

    def close(self) -> None:
        self._http.close()
