import json
import threading

from gateway.records import DecisionRecorder
from shared.contracts import PlanResult, SelectRequest, SelectResponse
from tests.gateway.fakes import observation_png

REQUEST = SelectRequest(observation=observation_png(), plans=[[[0.0, 0.0, 0.3, 0.0]] * 2])


def _answer(n: int) -> SelectResponse:
    plan = PlanResult(index=0, status="safe", reason="ok", score=1.0, frames=["png"])
    return SelectResponse(decision="execute", selected=0, plans=[plan], distractors=[], timings_ms={"total": 1.0},
                          request_id=f"r{n}")


def test_concurrent_appends_are_whole_lines(tmp_path):
    recorder = DecisionRecorder(tmp_path)
    threads = [threading.Thread(target=recorder.record, args=(REQUEST, _answer(n), b"{}")) for n in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    (path,) = tmp_path.glob("decisions-*.jsonl")
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert sorted(r["request_id"] for r in lines) == sorted(f"r{n}" for n in range(20))
    assert "frames" not in lines[0]["verdicts"][0]
    assert lines[0]["body_sha256"] == "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a"


def test_a_failed_write_is_logged_not_raised(tmp_path, caplog):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    assert DecisionRecorder(blocker).record(REQUEST, _answer(0)) is None
    assert "could not record" in caplog.text
