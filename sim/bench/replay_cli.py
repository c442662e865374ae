"""`reoi replay capture` and `reoi replay run`: the verifier's settings tried offline on captured bench trials.

    reoi replay capture --spec push --trials 20 --seed 0 --distractors sim/push/distractors/default.json \\
        --out out/replay/push-default-s0
    reoi replay run out/replay/push-default-s0 out/replay/push-default-s1 --set w_clearance=0.5 --set block_hold=false

(sim.bench.capture: the folder's files; sim.bench.replay: what is replayed and how it is scored.)
"""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path

import typer

replay_app = typer.Typer(help="Capture bench trials' verifier requests; replay them with other verifier settings.",
                         no_args_is_help=True)


@replay_app.command("capture")
def capture_command(
    out: Path = typer.Option(..., help="capture folder (e.g. out/replay/push-default-s0)"),
    trials: int = typer.Option(20, help="random task configurations"),
    seed: int = typer.Option(0, help="master seed of the trials' scene seeds (as `reoi bench --seed`)"),
    distractors: Path = typer.Option(None, exists=True, dir_okay=False, help="distractor file (default: the spec's "
                                     "simulator's default.json)"),
    plans: int = typer.Option(8, help="K candidate plans per trial"),
    horizon: int = typer.Option(8, help="T steps per plan"),
    spec: str = typer.Option(None, "--spec", help="task spec: a name in specs/ or a YAML path (default REOI_SPEC, "
                             "else kitchen)"),
    progress: bool = typer.Option(True, help="show a progress bar"),
) -> None:
    """Run bench trials in process (the bench's methods, no /v1/reimagine) and save every verifier request."""
    from reoi.spec_option import apply_spec
    from shared.settings import Settings
    from sim.bench.capture import RecordingStages, capture_trials
    from sim.bench.cli import local_trust_missing
    from sim.bench.client import LocalSystem
    from sim.embodiments import current

    apply_spec(spec)
    embodiment = current()
    distractors = distractors or embodiment.distractors
    settings = Settings().model_copy(update={"record_dir": out / "decisions"})
    system = LocalSystem(settings, stages=RecordingStages(settings))
    about = {"spec": os.environ["REOI_SPEC"], "embodiment": embodiment.name, "trials": trials}
    summary = asyncio.run(capture_trials(system, out, trials, seed, distractors, plans, horizon, embodiment.make_trial,
                                         local_trust_missing(settings), about, progress))
    planning = summary["live"]["planning"]
    typer.echo(f"{trials} trials captured in {out}; live: " + ", ".join(
        f"{m} {p['success_rate']:.2f} / {p['collision_rate']:.2f} / {p['escalation_rate']:.2f}" for m, p in planning.items())
        + " (success / collision / escalation)")


@replay_app.command("run")
def run_command(
    folders: list[Path] = typer.Argument(..., exists=True, file_okay=False, help="capture folders"),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE of a GeometryConfig field (YAML value), repeatable"),
    spec: str = typer.Option(None, "--spec", help="judge with this spec's verifier section (a name in specs/ or a "
                             "YAML path; default: each capture's own spec)"),
    json_out: Path = typer.Option(None, "--json", help="write the figures (and changed trials) here"),
    changes: bool = typer.Option(False, help="list the trials whose reoi choice differs from the live run's"),
) -> None:
    """Judge the captured requests again and print the bench's planning figures."""
    from shared.spec import SpecError, load_spec
    from sim.bench.replay import markdown, parse_overrides, replay

    try:
        overrides = parse_overrides(set_)
        chosen = load_spec(spec) if spec else None
        result = replay(folders, chosen, overrides)
    except (ValueError, SpecError) as exc:
        raise typer.BadParameter(str(exc)) from None
    typer.echo(markdown(result))
    if changes:
        for c in result["changes"]:
            typer.echo(json.dumps(c))
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=1) + "\n")
