"""`rig campaign --config C.toml --out DIR`: the thesis's chapter-6 lab day, a session per run
over frequency × voltage × repeats × flicks with the rests the thermal budget needs, into a
measured regime map (`DIR/regime-map.csv`, the columns of `rig sweep`); `rig campaign --resume
DIR` goes on after any stop (rig/campaign/README.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import (
    EXIT_BY_SIGNAL,
    EXIT_REFUSED,
    FLAG,
    Force,
    describe_error,
    fail,
    say,
)

# Exit codes as `rig run`'s: 0 every run done; 1 some runs failed (--resume retries them);
# 2 refused (config, an existing campaign, a busy solenoid); 128+N stopped by signal N.
EXIT_FAILED = 1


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
    force: Force = False,
    live: Annotated[
        bool | None,
        typer.Option(
            "--live/--no-live", metavar=FLAG, help="live progress (default: on a terminal only)"
        ),
    ] = None,
) -> None:
    """Run every cell of the grid on the rig or the twins, classify each run and write the
    measured regime map and its distribution diagram; Ctrl-C stops between or within runs
    (the output goes off) and --resume goes on. With --force a folder holding a campaign is
    started afresh (the earlier one kept in DIR/replaced/ until the new one is complete)."""
    from rig.campaign.runner import CampaignRunner, load_campaign, start_campaign
    from rig.session.thermal import SessionLockedError

    if resume is not None:
        if config is not None or out is not None:
            raise ValueError("--resume DIR takes no --config or --out (the folder has both)")
        folder = resume
    else:
        if config is None or out is None:
            raise ValueError("give --config C.toml --out DIR, or --resume DIR")
        start_campaign(config, out, force)
        folder = out
    chosen, state = load_campaign(folder)
    runner = CampaignRunner(chosen, state, folder, live=live)
    try:
        outcome = runner.run()
    except SessionLockedError as error:
        fail(describe_error(error), EXIT_REFUSED, "refused")
    style = "green" if outcome.done == outcome.total else "yellow"
    say(
        f"{outcome.done}/{outcome.total} runs done; map {outcome.map_path}",
        style,
        outcome.stop_reason,
    )
    for run_id in outcome.failed:
        say(f"{run_id} (see {folder}/runs/{run_id}.log)", "bold red", "  failed")
    if outcome.signal_name is not None:
        say(f"  continue with: rig campaign --resume {folder}")
        raise typer.Exit(EXIT_BY_SIGNAL.get(outcome.signal_name, EXIT_FAILED))
    if outcome.failed or outcome.done < outcome.total:
        raise typer.Exit(EXIT_FAILED)
    typer.echo(str(outcome.map_path))
