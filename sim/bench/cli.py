"""`reoi bench`: N random trials with novel distractors, four methods, the paper's tables.

By default the whole stack runs as local processes (reoi.stack.Stack, free loopback ports) and the
benchmark talks to the gateway over HTTP; `--gateway URL` uses a running gateway (rollout / verify
calls go to REOI_WORLD_MODEL_URL / REOI_VERIFIER_URL); `--in-process` runs the gateway's app on
LocalStages in this process (httpx's ASGI transport, no sockets).
"""

from __future__ import annotations

import asyncio
import json
import time
from contextlib import contextmanager
from pathlib import Path

import typer

from shared.settings import REPO_ROOT, Settings

REPORT_TRIALS = 3          # trials whose frames go into the HTML report
DEFAULT_REPORT = REPO_ROOT / "out" / "bench"


@contextmanager
def open_system(gateway: str | None, in_process: bool, log_dir: Path, api_key: str | None = None):
    """-> a sim.bench.client System; starts (and stops) the process stack when neither option is given."""
    from sim.bench.client import HttpSystem, LocalSystem

    settings = Settings()
    if in_process:
        yield LocalSystem(settings.model_copy(update={"record_dir": log_dir / "decisions"}))
    elif gateway:
        from shared.auth import CredentialError, read_service_token

        try:  # the trust-region fallback calls the world model and the verifier directly
            token = read_service_token(settings.service_token_file)
        except CredentialError:
            token = None
        yield HttpSystem(gateway, settings.world_model_url, settings.verifier_url, api_key=api_key, service_token=token)
    else:
        from reoi.registry import SERVICES
        from reoi.stack import Stack, free_port

        env = {"REOI_RECORD_DIR": str(log_dir / "decisions"), "REOI_STAGE_TIMEOUT_S": "300"}
        with Stack(SERVICES, ports={n: free_port() for n in SERVICES}, log_dir=log_dir / "logs", env=env,
                   ready_timeout_s=300) as stack:
            yield HttpSystem(stack.urls["gateway"], stack.urls["world_model"], stack.urls["verifier"],
                             api_key=stack.api_key, service_token=stack.service_token)


def local_trust_missing(settings: Settings) -> str | None:
    """Why mode trust_region is left out of a local run (an embedded world model without a trust region), or None."""
    checkpoint = settings.world_model_checkpoint
    if (settings.world_model_backend == "embedded" and (checkpoint / "config.json").exists()
            and not (checkpoint / "trust_region.safetensors").exists()):
        return f"no trust region in {checkpoint} (build one: `reoi train trust-region`)"
    return None


async def run_benchmark(system, trials: int, seed: int, distractors: Path, plans: int, horizon: int,
                        progress: bool = True, trial_maker=None, trust_missing: str | None = None) -> tuple[dict, list]:
    """-> (summary dict, TrialOutputs); the first REPORT_TRIALS keep their frames for the report.
    `trial_maker`: the embodiment's make_trial (sim.embodiments; default the current spec's); `trust_missing`:
    why trust_region is left out from the start (a local world model without a region), None: ask the gateway."""
    from tqdm import tqdm

    from sim.bench.methods import Methods
    from sim.bench.runner import run_trial, summarize
    from sim.bench.trials import trial_seeds
    from sim.distractor_spec import load_distractors
    from sim.embodiments import current

    trial_maker = trial_maker or current().make_trial
    specs, methods, outputs = load_distractors(distractors), Methods(system), []
    methods.trust_missing = trust_missing
    start = time.perf_counter()
    try:
        for i, s in enumerate(tqdm(trial_seeds(seed, trials), desc="trials", disable=not progress)):
            outputs.append(await run_trial(i, s, specs, plans, horizon, methods, keep=i < REPORT_TRIALS,
                                           trial_maker=trial_maker))
    finally:
        await system.aclose()
    summary = summarize([o.row for o in outputs], seed, str(distractors), plans, horizon)
    summary["wall_s"] = round(time.perf_counter() - start, 1)
    summary["system"] = system.name
    summary["trust_region_mode"] = f"left out: {methods.trust_missing}" if methods.trust_missing else "gateway"
    summary["rows"] = [o.row for o in outputs]
    return summary, outputs


def bench(
    trials: int = typer.Option(50, help="random task configurations"),
    seed: int = typer.Option(0, help="master seed: the trials' scene seeds are drawn from it"),
    distractors: Path = typer.Option(None, exists=True, dir_okay=False,
                                     help="distractor file (default: the spec's simulator's default.json: "
                                     "sim/distractors/ for the kitchen, sim/push/distractors/ for push)"),
    plans: int = typer.Option(8, help="K candidate plans per trial"),
    horizon: int = typer.Option(8, help="T steps per plan"),
    json_out: Path = typer.Option(None, "--json", help="write the summary JSON here"),
    report: Path = typer.Option(DEFAULT_REPORT, help="folder for report.html"),
    gateway: str = typer.Option(None, help="URL of a running gateway (default: start the stack)"),
    in_process: bool = typer.Option(False, "--in-process", help="the gateway app on LocalStages in this process, no sockets"),
    api_key: str = typer.Option(None, envvar="REOI_API_KEY", help="robot key for --gateway (`reoi keys add NAME`)"),
    progress: bool = typer.Option(True, help="show a progress bar"),
    spec: str = typer.Option(None, "--spec", help="task spec: a name in specs/ or a YAML path (default REOI_SPEC, "
                             "else kitchen); its simulator (sim/embodiments.py) makes the scenes"),
) -> None:
    """Reproduce the paper's Table 1 (prediction quality) and Table 2 (planning) in simulation."""
    from reoi.spec_option import apply_spec
    from sim.bench.report import print_tables, write_html

    from sim.embodiments import current

    apply_spec(spec)
    distractors = distractors or current().distractors
    report.mkdir(parents=True, exist_ok=True)
    trust_missing = None if gateway else local_trust_missing(Settings())
    with open_system(gateway, in_process, report, api_key) as system:
        summary, outputs = asyncio.run(run_benchmark(system, trials, seed, distractors, plans, horizon, progress,
                                                     trust_missing=trust_missing))
    print_tables(summary)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(summary, indent=1) + "\n")
    path = write_html(report, summary, outputs)
    typer.echo(f"{trials} trials in {summary['wall_s']} s; report: {path}" + (f", json: {json_out}" if json_out else ""))
