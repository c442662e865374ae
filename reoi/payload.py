"""Payload bytes per hop: what each stage call of one `/v1/select` puts on the wire, in each encoding.

`SizingStages` wraps any `gateway.stages.Stages` (LocalStages for the benchmark, fakes in tests) and
notes, for every call the flow makes, the request's and the answer's body size as JSON (tensors as
base64) and as a binary tensor body (shared.wire). Sizing encodes each message twice, so the calls it
wraps are not timed.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from shared import wire

OPERATIONS = ("rollout", "segment", "inpaint", "depth", "distractors", "verify")


def body_sizes(message: BaseModel) -> dict[str, int]:
    """{"json": bytes, "binary": bytes} of one message's body."""
    return {"json": len(message.model_dump_json().encode()), "binary": wire.body_length(wire.encode_parts(message))}


class SizingStages:
    """`inner`, noting the body sizes of each call in `hops` (in call order)."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.name, self.hops = f"sizing({inner.name})", []

    @property
    def model(self) -> str | None:
        return self.inner.model

    def __getattr__(self, name: str) -> Any:
        operation = getattr(self.inner, name)
        if name not in OPERATIONS:
            return operation

        async def sized(request: BaseModel) -> BaseModel:
            answer = await operation(request)
            request_size, answer_size = body_sizes(request), body_sizes(answer)
            self.hops.append({"call": name, **{enc: {"request": request_size[enc], "response": answer_size[enc]}
                                                for enc in ("json", "binary")}})
            return answer
        return sized


def totals(hops: list[dict]) -> dict[str, int]:
    """Bytes of all hops together, per encoding (requests and answers)."""
    return {enc: sum(h[enc]["request"] + h[enc]["response"] for h in hops) for enc in ("json", "binary")}
