"""Nothing is lost: every decision the robot got, appended as one JSON line per answer.

Files are `<record_dir>/decisions-YYYY-MM-DD.jsonl` (UTC day). Each line holds the request id, the
time, the mode, the decision, the selected plan, the verdicts (without frames), the distractors,
the timings, the sha256 of the exact request body and the plan array (K,T,4 nested lists), so any
answer can be traced back to what the robot asked. Writing is thread-safe and never raises into
the request path: a failed write is logged.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
from datetime import datetime, timezone
from pathlib import Path

from shared.contracts import SelectRequest, SelectResponse

log = logging.getLogger("reoi.gateway.records")


class DecisionRecorder:
    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self._lock = threading.Lock()

    def path_for(self, when: datetime) -> Path:
        return self.directory / f"decisions-{when:%Y-%m-%d}.jsonl"

    def record(self, request: SelectRequest, response: SelectResponse, body: bytes | None = None) -> Path | None:
        """Append one line; -> the file written, or None if writing failed (logged)."""
        try:
            now = datetime.now(timezone.utc)
            line = json.dumps({
                "request_id": response.request_id,
                "time": now.isoformat(timespec="milliseconds"),
                "mode": request.mode,
                "decision": response.decision,
                "selected": response.selected,
                "verdicts": [p.model_dump(exclude={"frames"}) for p in response.plans],
                "distractors": [d.model_dump() for d in response.distractors],
                "timings_ms": response.timings_ms,
                "body_sha256": hashlib.sha256(body if body is not None else request.model_dump_json().encode()).hexdigest(),
                "instruction": request.instruction,
                "plans": request.plans,
            }, separators=(",", ":"))
            path = self.path_for(now)
            with self._lock:
                path.parent.mkdir(parents=True, exist_ok=True)
                with path.open("a", encoding="utf-8") as handle:
                    handle.write(line + "\n")
            return path
        except Exception:  # noqa: BLE001 - recording must never fail the robot's request
            log.exception("could not record decision %s", getattr(response, "request_id", "?"))
            return None
