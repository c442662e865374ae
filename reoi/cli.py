"""The `reoi` console script: one typer app composed of each area's own sub-app.

Sub-apps import their heavy dependencies (torch, cv2) inside the commands, so `reoi --help`
and `reoi serve segmentation` stay cheap. The simulator's commands (`reoi sim`, `reoi bench`) are offered
only where sim/ is installed: the serving images (docker/Dockerfile light, torch) do not carry it.
"""

from __future__ import annotations

from typing import Optional

import typer

from reoi.errors import ReoiGroup, state
from services.world_model.cli import train_app
from services.depth.cli import train_depth_command
from services.world_model.trust_cli import build_trust_region_command
from reoi.serve_cli import serve, up
from reoi.keys_cli import keys_app
from reoi.audit_cli import audit_app
from reoi.ray_cli import ray_app
from reoi.demo import demo
from reoi.latency import bench_latency
from reoi.hop_bench import bench_hop
from reoi.settings_table import settings_command

try:
    from sim.bench.cli import bench
    from sim.bench.replay_cli import replay_app
    from sim.cli import app as sim_app
except ModuleNotFoundError as exc:   # a serving image: no simulator
    if exc.name != "sim":
        raise
    bench = sim_app = replay_app = None

app = typer.Typer(help="ReOI: world-model plan verification robust to novel visual distractors.", no_args_is_help=True,
                  cls=ReoiGroup)


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"reoi {version('reoi')}")
        except PackageNotFoundError:
            typer.echo("reoi (not installed: no package metadata)")
        raise typer.Exit()


@app.callback()
def main(
    version: Optional[bool] = typer.Option(None, "--version", callback=_print_version, is_eager=True,
                                           help="print the installed version and exit"),
    debug: bool = typer.Option(False, "--debug", help="on an error, show the full traceback (also: REOI_LOG_LEVEL=debug)"),
) -> None:
    """ReOI: world-model plan verification robust to novel visual distractors."""
    state.debug = debug


if sim_app is not None:
    app.add_typer(sim_app, name="sim", help="Kitchen simulator: scenes, datasets, world-model evaluation.")
    app.command()(bench)
    app.add_typer(replay_app, name="replay", help="Capture bench trials' verifier requests; replay them offline.")
app.add_typer(train_app, name="train", help="Train the embedded models.")
app.add_typer(keys_app, name="keys", help="Robot API keys and the internal service token.")
app.add_typer(audit_app, name="audit", help="Check the decision log's hash chain.")
app.add_typer(ray_app, name="ray", help="The services on Ray Serve: a local multi-node cluster (`up`), its `status`.")
train_app.command("depth")(train_depth_command)
train_app.command("trust-region")(build_trust_region_command)
app.command()(serve)
app.command()(up)
app.command()(demo)
app.command("bench-latency")(bench_latency)
app.command("bench-hop")(bench_hop)
app.command("settings")(settings_command)

if __name__ == "__main__":  # pragma: no cover
    app()
