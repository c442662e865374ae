"""The decision log, an audit trail: every answer the robot got, one hash-chained JSON line each.

Files are `<record_dir>/decisions-YYYY-MM-DD.jsonl` (UTC day). Each line holds the server's unique
`decision_id` beside the client's `request_id`, the authenticated `client`, the time, the mode, the
decision, the selected plan, the verdicts (without frames), the distractors, the timings, the
sha256 of the exact request body, the plan array (K,T,A nested lists), `stages` (per stage service the
backend, model@version and precision its GET /v1/info last reported, `gateway.agreement`; null before the
gateway's first readiness probe), and the chain:

    seq          0, 1, 2, ... across every file of the folder (days included)
    prev_sha256  the previous record's `sha256` (GENESIS for the first record of the folder)
    sha256       sha256 of this record's canonical JSON without the `sha256` key

so an edited, dropped, inserted or reordered line breaks the chain at that line (`reoi audit
verify`, gateway/audit.py). The chain is tamper-evident, not tamper-proof: whoever can rewrite the
whole folder from a point on can recompute it (anchor the latest `sha256` elsewhere for that).

Durability: each record is written, flushed and fsynced (and a new day's file's directory entry
fsynced) before `record` returns, under a lock, so the gateway answers only what is on disk; there
is no group commit, hence no loss window. A failed write raises RecordError: the gateway then
answers escalate, never execute, and `problem()` (its /readyz) says why until a probe write into the
folder succeeds again. One gateway process writes a folder (the chain is kept in memory).
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import uuid
from datetime import datetime, timezone
from pathlib import Path

from shared.contracts import SelectRequest, SelectResponse

GENESIS = "0" * 64
FILE_GLOB = "decisions-*.jsonl"
_PROBE = ".write-probe"


class RecordError(RuntimeError):
    """The decision could not be recorded (the folder or file is unwritable, or the chain's tail unreadable)."""


def new_decision_id() -> str:
    return uuid.uuid4().hex


def canonical(record: dict) -> str:
    """The one JSON text a record is hashed and written as: sorted keys, no spaces, ASCII only."""
    return json.dumps(record, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def record_hash(record: dict) -> str:
    """sha256 of the record's canonical JSON without its own `sha256` key."""
    return hashlib.sha256(canonical({k: v for k, v in record.items() if k != "sha256"}).encode()).hexdigest()


def record_files(directory: Path) -> list[Path]:
    """The folder's decision files, oldest first (their names sort by day)."""
    return sorted(Path(directory).glob(FILE_GLOB))


def _last_line(path: Path, block: int = 1 << 16) -> bytes | None:
    """The last non-empty line of `path` without reading the whole file; None if it has none."""
    with path.open("rb") as handle:
        end = handle.seek(0, os.SEEK_END)
        data = b""
        while end > 0:
            start = max(0, end - block)
            handle.seek(start)
            data = handle.read(end - start) + data
            end = start
            stripped = data.rstrip(b"\n")
            if b"\n" in stripped or end == 0:
                return stripped.rsplit(b"\n", 1)[-1] or None
    return None


def chain_tail(directory: Path) -> tuple[int, str]:
    """(next seq, prev_sha256) to continue the chain of `directory`; RecordError if its last record is unreadable."""
    for path in reversed(record_files(directory)):
        line = _last_line(path)
        if line is None:
            continue
        try:
            last = json.loads(line)
            return int(last["seq"]) + 1, str(last["sha256"])
        except (ValueError, KeyError, TypeError):
            raise RecordError(f"the last line of {path.name} is not a chained record; "
                              f"run `reoi audit verify {path}` and repair the log before recording more") from None
    return 0, GENESIS


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class DecisionRecorder:
    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self._lock = threading.Lock()
        self._tail: tuple[int, str] | None = None   # (next seq, prev sha256), loaded from disk on first use
        self.last_error: str | None = None

    def path_for(self, when: datetime) -> Path:
        return self.directory / f"decisions-{when:%Y-%m-%d}.jsonl"

    def _entry(self, request: SelectRequest, response: SelectResponse, body: bytes | None, client: str | None,
               now: datetime, stages: dict | None) -> dict:
        return {
            "decision_id": response.decision_id or new_decision_id(),
            "request_id": response.request_id,
            "client": client,
            "time": now.isoformat(timespec="milliseconds"),
            "mode": request.mode,
            "decision": response.decision,
            "selected": response.selected,
            "verdicts": [p.model_dump(mode="json", exclude={"frames"}) for p in response.plans],
            "distractors": [d.model_dump(mode="json") for d in response.distractors],
            "timings_ms": response.timings_ms,
            "body_sha256": hashlib.sha256(body if body is not None else request.model_dump_json().encode()).hexdigest(),
            "instruction": request.instruction,
            "plans": request.plans,
            "stages": stages,
        }

    def record(self, request: SelectRequest, response: SelectResponse, body: bytes | None = None,
               client: str | None = None, stages: dict[str, dict[str, str]] | None = None) -> Path:
        """Append one chained record, flushed and fsynced; -> the file written. RecordError if it is not on disk.
        `stages`: what each stage runs (gateway.agreement.stage_model), as the gateway last read it."""
        now = datetime.now(timezone.utc)
        entry = self._entry(request, response, body, client, now, stages)
        path = self.path_for(now)
        with self._lock:
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
                if self._tail is None:
                    self._tail = chain_tail(self.directory)
                seq, prev = self._tail
                entry.update(seq=seq, prev_sha256=prev)
                entry["sha256"] = record_hash(entry)
                new_file = not path.exists()
                with path.open("a", encoding="utf-8") as handle:
                    handle.write(canonical(entry) + "\n")
                    handle.flush()
                    os.fsync(handle.fileno())
                if new_file:
                    _fsync_dir(self.directory)
            except (OSError, RecordError) as exc:
                self._tail = None  # re-read from disk next time: a partial write must not fork the chain
                self.last_error = f"cannot write the decision log in {self.directory}: {exc}"
                raise RecordError(self.last_error) from exc
            self._tail = (seq + 1, entry["sha256"])
            self.last_error = None
        return path

    def problem(self) -> str | None:
        """Why decisions cannot be recorded now (for /readyz), or None: the chain's tail must be readable
        and a probe file in the folder writable and fsyncable."""
        with self._lock:
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
                if self._tail is None:
                    self._tail = chain_tail(self.directory)
                probe = self.directory / _PROBE
                with probe.open("w") as handle:
                    handle.write("ok")
                    handle.flush()
                    os.fsync(handle.fileno())
                probe.unlink()
            except (OSError, RecordError) as exc:
                self._tail = None
                self.last_error = f"cannot write the decision log in {self.directory}: {exc}"
                return self.last_error
            self.last_error = None
            return None
