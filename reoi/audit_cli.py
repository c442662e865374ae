"""`reoi audit verify PATH...`: check the decision log's hash chain; non-zero exit naming each bad line."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

audit_app = typer.Typer(no_args_is_help=True)


@audit_app.command("verify")
def verify_log(
    paths: Annotated[list[Path], typer.Argument(help="decision files (decisions-YYYY-MM-DD.jsonl) or their folder")],
) -> None:
    """Verify the chain across the files in day order: exit 1 on an edited, dropped, inserted or reordered line."""
    from gateway.audit import verify

    report = verify(paths)
    for problem in report.problems:
        typer.echo(problem, err=True)
    if not report.ok:
        typer.echo(f"FAILED: {len(report.problems)} problem(s) in {report.records} records, "
                   f"{len(report.files)} file(s)")
        raise typer.Exit(1)
    typer.echo(f"ok: {report.records} records in {len(report.files)} file(s), chain intact; "
               f"last sha256 {report.last_sha256}")
