"""`reoi settings`: the settings in effect, and the README's settings table generated from
shared/settings.py (every field's default and `description=`).

    reoi settings                     the values this environment gives (secrets masked)
    reoi settings --markdown          the README table, printed
    reoi settings --update-readme     rewrite README.md between the settings-table markers
"""

from __future__ import annotations

from pathlib import Path

import typer

from shared.settings import REPO_ROOT, Settings

START, END = "<!-- settings-table:start -->", "<!-- settings-table:end -->"
README = REPO_ROOT / "README.md"
REGENERATE = "reoi settings --update-readme"
_BOUNDS = (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<"))


def _shown(value: object) -> str:
    """A default as the README shows it: paths relative to the repository, None as unset."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, Path):
        value = value.relative_to(REPO_ROOT) if value.is_relative_to(REPO_ROOT) else value
    return f"`{value}`" if str(value) else '`""`'


def _bounds(field) -> str:
    found = [f"{sign} {getattr(m, attr)}" for m in field.metadata for attr, sign in _BOUNDS if hasattr(m, attr)]
    return f" ({', '.join(found)})" if found else ""


def env_name(name: str) -> str:
    return f"{Settings.model_config.get('env_prefix', '')}{name}".upper()


def settings_markdown() -> str:
    """The Markdown table of every Settings field: environment variable, default, description."""
    rows = ["| setting | default | meaning |", "|---|---|---|"]
    for name, field in Settings.model_fields.items():
        meaning = (field.description or "").replace("|", "\\|") + _bounds(field)
        rows.append(f"| `{env_name(name)}` | {_shown(field.default)} | {meaning} |")
    return "\n".join(rows)


def readme_table(text: str) -> str:
    """The table between the markers of a README's text (ValueError without them)."""
    if START not in text or END not in text:
        raise ValueError(f"README has no {START} ... {END} block")
    return text.split(START, 1)[1].split(END, 1)[0].strip()


def with_table(text: str, table: str) -> str:
    """text with the block between the markers replaced by table."""
    readme_table(text)
    head, rest = text.split(START, 1)
    return f"{head}{START}\n{table}\n{END}{rest.split(END, 1)[1]}"


def settings_command(
    markdown: bool = typer.Option(False, "--markdown", help="print the README's settings table (defaults, not values)"),
    update_readme: bool = typer.Option(False, "--update-readme", help=f"rewrite the table in {README.name} in place"),
) -> None:
    """Show the REOI_* settings in effect, or generate the README's settings table."""
    if update_readme:
        README.write_text(with_table(README.read_text(encoding="utf-8"), settings_markdown()), encoding="utf-8")
        typer.echo(f"updated the settings table in {README}")
        return
    if markdown:
        typer.echo(settings_markdown())
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="settings in effect (environment and .env)")
    for column in ("setting", "value"):
        table.add_column(column)
    for name, value in Settings().model_dump().items():
        table.add_row(env_name(name), str(value))
    Console().print(table)
