"""`--spec NAME|PATH` of `reoi up`, `reoi serve`, `reoi demo` and `reoi bench`.

The choice travels as REOI_SPEC, so every process this command starts (and its own settings) runs
with it. The spec is loaded here first: a bad one is a clear CLI error naming the file and the field.
"""

from __future__ import annotations

import os
from typing import Annotated, Optional

import typer

from shared.spec import SpecError, TaskSpec, load_spec, spec_path

SpecOption = Annotated[Optional[str], typer.Option(
    "--spec", help="task spec: a name in specs/ (kitchen) or a YAML path; default REOI_SPEC, else kitchen")]


def apply_spec(spec: str | None) -> TaskSpec:
    """Loads `spec` (None: REOI_SPEC or kitchen), exports it as REOI_SPEC; typer.BadParameter if it is bad."""
    from shared.settings import get_settings

    chosen = spec or os.environ.get("REOI_SPEC") or "kitchen"
    try:
        loaded = load_spec(chosen)
    except SpecError as exc:
        raise typer.BadParameter(str(exc), param_hint="--spec / REOI_SPEC") from None
    path = spec_path(chosen)
    named = path.parent.name == "specs" and os.sep not in chosen      # a name in specs/, kept as a name
    os.environ["REOI_SPEC"] = chosen if named else str(path.resolve())
    get_settings.cache_clear()
    return loaded


def check_backend_fits(service: str, settings, spec: TaskSpec) -> None:
    """Before starting `service`: its configured checkpoint must fit `spec` (typer.BadParameter naming the mismatch)."""
    import importlib

    try:
        backends = importlib.import_module(f"services.{service}.backends")
    except ModuleNotFoundError:
        return
    check = getattr(backends, "spec_mismatches", None)
    problems = check(settings, spec) if callable(check) else []
    if problems:
        raise typer.BadParameter(f"{service}'s checkpoint does not fit spec {spec.name!r}: {'; '.join(problems)}",
                                 param_hint="--spec / REOI_SPEC")
