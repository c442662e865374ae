"""`reoi keys init` and `reoi keys add NAME`: the robot API keys file and the internal service token."""

from __future__ import annotations

from typing import Annotated

import typer

keys_app = typer.Typer(no_args_is_help=True)


@keys_app.command("init")
def init_keys() -> None:
    """Create REOI_API_KEYS_FILE (empty) and REOI_SERVICE_TOKEN_FILE (a new token) if missing; mode 0600."""
    from shared.auth import init_files
    from shared.settings import get_settings

    settings = get_settings()
    created = init_files(settings.api_keys_file, settings.service_token_file)
    for path in (settings.api_keys_file, settings.service_token_file):
        typer.echo(f"{'created' if path in created else 'exists '} {path}")


@keys_app.command("add")
def add_key(name: Annotated[str, typer.Argument(help="the robot's name, recorded with its every decision")]) -> None:
    """Append a new key's sha256 under NAME; print the key once, as the last line (it is stored nowhere)."""
    from shared.auth import add_key as append_key
    from shared.settings import get_settings

    settings = get_settings()
    try:
        key = append_key(settings.api_keys_file, name)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="NAME") from None
    typer.echo(f"added {name!r} to {settings.api_keys_file}; its key (shown once, "
               "send it as `Authorization: Bearer <key>`):")
    typer.echo(key)
