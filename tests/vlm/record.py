"""Record a real server's answer to the test scene as a replay recording (never run by the tests).

    REOI_VLM_BASE_URL=... REOI_VLM_MODEL=... REOI_VLM_API_KEY=... \
        python -m tests.vlm.record NAME {distractors,verify} [--description TEXT] [--out DIR]

Sends exactly the request the openai backend builds for tests/vlm/scene.py's distractor or verify
request and writes DIR/NAME.json (default tests/vlm/recordings/): the envelope of
tests/vlm/replay_server.py with the HTTP status, the `Retry-After` header if any, and the body. Only
what came back is written -- never the request, so never its Authorization header.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import httpx

from services.verifier.backends.openai_vlm import OpenAIVLMBackend
from services.verifier.serving import VerifierServing
from services.verifier.vlm_client import ChatClient, VLMError
from shared.settings import Settings
from tests.vlm.scene import distractor_request, verify_request

RECORDINGS = Path(__file__).parent / "recordings"


class RecordingTransport(httpx.HTTPTransport):
    """An HTTP transport that keeps every response it received (read in full)."""

    def __init__(self) -> None:
        super().__init__()
        self.responses: list[httpx.Response] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        response = super().handle_request(request)
        response.read()
        self.responses.append(response)
        return response


def envelope(response: httpx.Response, description: str) -> dict:
    headers = {"Retry-After": response.headers["retry-after"]} if "retry-after" in response.headers else {}
    return {"description": description, "status": response.status_code, "headers": headers, "delay_s": 0.0,
            "body": response.json()}


def record(kind: str, settings: Settings) -> list[httpx.Response]:
    """Ask once (no retries) and return the responses received, the last one being the answer."""
    transport = RecordingTransport()
    client = ChatClient(settings.vlm_base_url or "", settings.vlm_api_key, settings.vlm_timeout_s, 0, 0.0,
                        transport=transport)
    serving = VerifierServing(OpenAIVLMBackend(client, settings.vlm_model or ""))
    try:
        serving.identify_distractors(distractor_request()) if kind == "distractors" else serving.verify(verify_request())
    except VLMError as exc:  # a 4xx/5xx is worth recording too
        print(f"the backend raised: {exc}")
    finally:
        client.close()
    return transport.responses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("name")
    parser.add_argument("kind", choices=("distractors", "verify"))
    parser.add_argument("--description", default="")
    parser.add_argument("--out", type=Path, default=RECORDINGS)
    args = parser.parse_args()
    settings = Settings()
    responses = record(args.kind, settings)
    if not responses:
        raise SystemExit("no response received")
    description = args.description or f"{settings.vlm_model} answering the test scene's {args.kind} request"
    path = args.out / f"{args.name}.json"
    path.write_text(json.dumps(envelope(responses[-1], description), indent=2) + "\n")
    print(f"wrote {path} ({responses[-1].status_code})")


if __name__ == "__main__":
    main()
