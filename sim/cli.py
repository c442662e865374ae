"""`reoi sim ...` commands (owned by the simulator)."""
import typer

app = typer.Typer(no_args_is_help=True)
