"""The decision log as an audit trail: whole fsynced lines, a hash chain across files, `reoi audit verify`."""

import json
import os
import threading

import pytest
from typer.testing import CliRunner

from gateway.audit import verify
from gateway.records import GENESIS, DecisionRecorder, RecordError, record_hash
from shared.contracts import PlanResult, SelectRequest, SelectResponse
from tests.gateway.fakes import observation_png

REQUEST = SelectRequest(observation=observation_png(), plans=[[[0.0, 0.0, 0.3, 0.0]] * 2])


def _answer(n: int) -> SelectResponse:
    plan = PlanResult(index=0, status="safe", reason="ok", score=1.0, frames=["png"])
    return SelectResponse(decision="execute", selected=0, plans=[plan], distractors=[], timings_ms={"total": 1.0},
                          request_id=f"r{n}", decision_id=f"d{n}")


def _write(recorder: DecisionRecorder, n: int) -> None:
    for i in range(n):
        recorder.record(REQUEST, _answer(i), b"{}", client="robot-a")


def _lines(path):
    return path.read_text().splitlines()


def test_concurrent_appends_are_whole_lines_of_one_chain(tmp_path):
    recorder = DecisionRecorder(tmp_path)
    threads = [threading.Thread(target=recorder.record, args=(REQUEST, _answer(n), b"{}")) for n in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    (path,) = tmp_path.glob("decisions-*.jsonl")
    lines = [json.loads(line) for line in _lines(path)]
    assert sorted(r["request_id"] for r in lines) == sorted(f"r{n}" for n in range(20))
    assert "frames" not in lines[0]["verdicts"][0]
    assert lines[0]["body_sha256"] == "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a"
    assert [r["seq"] for r in lines] == list(range(20)) and lines[0]["prev_sha256"] == GENESIS
    assert all(b["prev_sha256"] == a["sha256"] == record_hash(a) for a, b in zip(lines, lines[1:]))
    assert verify([path]).ok


def test_every_record_is_fsynced_before_record_returns(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd))[1])
    _write(DecisionRecorder(tmp_path), 3)
    assert len(synced) >= 3 + 1  # one per record, plus the folder entry of the new day's file


def test_record_carries_decision_id_and_client(tmp_path):
    DecisionRecorder(tmp_path).record(REQUEST, _answer(7), b"{}", client="robot-a")
    (record,) = [json.loads(line) for line in _lines(next(tmp_path.glob("*.jsonl")))]
    assert record["decision_id"] == "d7" and record["request_id"] == "r7" and record["client"] == "robot-a"


def test_the_chain_continues_across_days_and_restarts(tmp_path):
    _write(DecisionRecorder(tmp_path), 2)
    (today,) = tmp_path.glob("*.jsonl")
    yesterday = tmp_path / "decisions-2000-01-01.jsonl"
    today.rename(yesterday)                  # as if those two were written on an earlier day
    _write(DecisionRecorder(tmp_path), 2)    # a restarted gateway picks the chain up from disk
    (today,) = [p for p in tmp_path.glob("*.jsonl") if p != yesterday]
    first_today = json.loads(_lines(today)[0])
    assert first_today["seq"] == 2 and first_today["prev_sha256"] == json.loads(_lines(yesterday)[-1])["sha256"]
    report = verify([tmp_path])
    assert report.ok and report.records == 4 and report.files == [yesterday, today]


def test_a_failed_write_raises_and_reports_not_ready_until_fixed(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    recorder = DecisionRecorder(blocker / "decisions")
    with pytest.raises(RecordError, match="cannot write the decision log"):
        recorder.record(REQUEST, _answer(0))
    assert "cannot write" in recorder.problem()
    blocker.unlink()
    assert recorder.problem() is None
    recorder.record(REQUEST, _answer(1))


def test_a_failed_fsync_is_a_failed_record(tmp_path, monkeypatch):
    recorder = DecisionRecorder(tmp_path)
    _write(recorder, 1)

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(RecordError, match="No space"):
        recorder.record(REQUEST, _answer(1))
    assert "No space" in recorder.problem()


def test_an_unreadable_tail_is_not_chained_onto(tmp_path):
    (tmp_path / "decisions-2000-01-01.jsonl").write_text('{"torn": \n')
    recorder = DecisionRecorder(tmp_path)
    assert "not a chained record" in recorder.problem()
    with pytest.raises(RecordError):
        recorder.record(REQUEST, _answer(0))


# ---- reoi audit verify ------------------------------------------------------------------------------


@pytest.fixture
def log_file(tmp_path):
    _write(DecisionRecorder(tmp_path), 5)
    (path,) = tmp_path.glob("*.jsonl")
    return path


def _audit(*paths):
    from reoi.cli import app

    return CliRunner().invoke(app, ["audit", "verify", *map(str, paths)])


def test_audit_verify_passes_an_intact_log(log_file):
    result = _audit(log_file)
    assert result.exit_code == 0, result.output
    assert "ok: 5 records" in result.output


def test_audit_verify_names_an_edited_line(log_file):
    lines = _lines(log_file)
    lines[2] = lines[2].replace('"decision":"execute"', '"decision":"escalate"')
    log_file.write_text("\n".join(lines) + "\n")
    result = _audit(log_file)
    assert result.exit_code == 1
    assert f"{log_file}:3: edited" in result.output


def test_audit_verify_names_an_edited_line_whose_hash_was_recomputed(log_file):
    lines = _lines(log_file)
    record = json.loads(lines[1])
    record["selected"] = None
    record["sha256"] = record_hash(record)
    lines[1] = json.dumps(record)
    log_file.write_text("\n".join(lines) + "\n")
    result = _audit(log_file)
    assert result.exit_code == 1 and f"{log_file}:3: prev_sha256" in result.output


def test_audit_verify_names_a_dropped_line(log_file):
    lines = _lines(log_file)
    del lines[3]
    log_file.write_text("\n".join(lines) + "\n")
    result = _audit(log_file)
    assert result.exit_code == 1 and f"{log_file}:4: seq 4, expected 3" in result.output


def test_audit_verify_names_reordered_lines(log_file):
    lines = _lines(log_file)
    lines[1], lines[2] = lines[2], lines[1]
    log_file.write_text("\n".join(lines) + "\n")
    result = _audit(log_file)
    assert result.exit_code == 1 and f"{log_file}:2: seq 2, expected 1" in result.output


def test_audit_verify_rejects_garbage_and_missing_files(log_file, tmp_path):
    log_file.write_text(log_file.read_text() + "not json\n")
    result = _audit(log_file)
    assert result.exit_code == 1 and f"{log_file}:6: not a chained decision record" in result.output
    assert _audit(tmp_path / "nothing-here").exit_code == 1
