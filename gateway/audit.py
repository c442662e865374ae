"""Verify the decision log's hash chain (gateway/records.py): `reoi audit verify PATH...`.

Files are checked in name order (days) as one chain. Each line must be a JSON record whose
`sha256` matches its content (else: edited), whose `prev_sha256` is the previous record's `sha256`
and whose `seq` follows the previous one (else: a line before it was dropped, inserted or moved).
The first record checked continues from what it claims unless its `seq` is 0, which must start
from GENESIS. After a break the check resynchronises on the line that broke, so each damaged
place is named once.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from gateway.records import GENESIS, record_files, record_hash


@dataclass
class AuditReport:
    records: int = 0
    files: list[Path] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)   # "FILE:LINE: what is wrong"
    last_sha256: str | None = None

    @property
    def ok(self) -> bool:
        return not self.problems and self.records > 0


def expand(paths: list[Path]) -> list[Path]:
    """Files as given; a folder -> its decision files. Name order overall (days)."""
    out: list[Path] = []
    for path in map(Path, paths):
        out.extend(record_files(path) if path.is_dir() else [path])
    return sorted(dict.fromkeys(out), key=lambda p: (p.name, str(p)))


def verify(paths: list[Path]) -> AuditReport:
    report = AuditReport(files=expand(paths))
    seq, prev = None, None   # what the next record must carry; None: take the first record's word
    for path in report.files:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            report.problems.append(f"{path}: cannot read it: {exc}")
            continue
        for number, line in enumerate(lines, 1):
            where = f"{path}:{number}"
            if not line.strip():
                report.problems.append(f"{where}: empty line")
                continue
            try:
                record = json.loads(line)
                own, claimed_prev, claimed_seq = record["sha256"], record["prev_sha256"], int(record["seq"])
            except (ValueError, KeyError, TypeError):
                report.problems.append(f"{where}: not a chained decision record")
                seq, prev = None, None
                continue
            report.records += 1
            if record_hash(record) != own:
                report.problems.append(f"{where}: edited: its sha256 does not match its content")
            if seq is None and claimed_seq == 0 and claimed_prev != GENESIS:
                report.problems.append(f"{where}: seq 0 must start from GENESIS")
            if seq is not None and claimed_seq != seq:
                report.problems.append(f"{where}: seq {claimed_seq}, expected {seq}: a line was dropped, "
                                       "inserted or moved before it")
            elif prev is not None and claimed_prev != prev:
                report.problems.append(f"{where}: prev_sha256 is not the previous record's sha256: "
                                       "the line before it was edited, dropped or moved")
            seq, prev = claimed_seq + 1, own
    report.last_sha256 = prev
    if not report.files:
        report.problems.append("no decision files found")
    return report
