"""`reoi train ...` commands (owned by the world-model service)."""
import typer

train_app = typer.Typer(no_args_is_help=True)
