"""`rig campaign --config C.toml --out DIR`: the thesis's chapter-6 lab day, a session per run
over frequency × voltage × repeats × flicks with the rests the thermal budget needs, into a
measured regime map (`DIR/regime-map.csv`, the columns of `rig sweep`); `rig campaign --resume
DIR` goes on after any stop (rig/campaign/README.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import console, user_errors

# Exit codes as `rig run`'s: 0 every run done; 1 some runs failed (run --resume to retry
# them); 2 refused (config, an existing campaign, a busy solenoid); 128+N stopped by signal N.
EXIT_FAILED = 1
EXIT_REFUSED = 2
EXIT_BY_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}


def register(app: typer.Typer) -> None:
    app.command("campaign")(campaign)


def campaign(
    config: Annotated[
        Path | None, typer.Option("--config", "-c", help="campaign config TOML")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="the campaign's folder")] = None,
    resume: Annotated[
        Path | None, typer.Option(help="go on with the campaign in this folder")
    ] = None,
    force: Annotated[
        bool, typer.Option(help="start afresh in a folder that holds a campaign (deletes it)")
    ] = False,
    live: Annotated[
        bool | None,
        typer.Option("--live/--no-live", help="live progress (default: on a terminal only)"),
    ] = None,
) -> None:
    """Run every cell of the grid on the rig or the twins, classify each run and write the
    measured regime map and its distribution diagram; Ctrl-C stops between or within runs
    (the output goes off) and --resume goes on."""
    with user_errors():
        from rig.campaign.runner import CampaignRunner, load_campaign, start_campaign
        from rig.session.thermal import SessionLockedError

        if resume is not None:
            if config is not None or out is not None:
                raise ValueError("--resume DIR takes no --config or --out (the folder has both)")
            chosen, state = load_campaign(resume)
            folder = resume
        else:
            if config is None or out is None:
                raise ValueError("give --config C.toml --out DIR, or --resume DIR")
            start_campaign(config, out, force)
            chosen, state = load_campaign(out)
            folder = out
        runner = CampaignRunner(chosen, state, folder, live=live)
    try:
        outcome = runner.run()
    except SessionLockedError as error:
        console.print(f"[bold red]refused:[/] {error}")
        raise typer.Exit(EXIT_REFUSED) from error
    style = "green" if outcome.done == outcome.total else "yellow"
    console.print(
        f"[{style}]{outcome.stop_reason}[/]: {outcome.done}/{outcome.total} runs done; "
        f"map {outcome.map_path}"
    )
    for run_id in outcome.failed:
        console.print(f"  [bold red]failed:[/] {run_id} (see {folder}/runs/{run_id}.log)")
    if outcome.signal_name is not None:
        console.print(f"  continue with: rig campaign --resume {folder}")
        raise typer.Exit(EXIT_BY_SIGNAL.get(outcome.signal_name, EXIT_FAILED))
    if outcome.failed or outcome.done < outcome.total:
        raise typer.Exit(EXIT_FAILED)
    typer.echo(str(outcome.map_path))
