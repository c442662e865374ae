"""The recorder writes what the replay server answered in the replay envelope, without the request."""

from __future__ import annotations

import json

from tests.vlm.conftest import API_KEY, vlm_settings
from tests.vlm.record import envelope, record
from tests.vlm.replay_server import load_recording


def test_a_recorded_answer_replays_as_itself(replay):
    replay.queue("rate_limited", "response_format_unsupported", "verify_fenced")
    first = record("distractors", vlm_settings(replay))  # no retries: the 429 is the answer
    assert [r.status_code for r in first] == [429]
    assert envelope(first[-1], "d")["headers"] == {"Retry-After": "0.05"}
    responses = record("verify", vlm_settings(replay))
    assert [r.status_code for r in responses] == [400, 200]
    written = envelope(responses[-1], "verify, recorded")
    assert written["body"] == load_recording("verify_fenced")["body"] and written["status"] == 200
    assert API_KEY not in json.dumps(written)
