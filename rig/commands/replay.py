"""`rig replay SESSION.mcap`: a recording through the live view at a chosen speed, or on to
`rig analyze`."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import FLAG, Force, refuse_existing_outputs, say
from rig.commands.analyze import ANALYSIS_OUTPUTS, default_analysis_folder


def register(app: typer.Typer) -> None:
    app.command("replay")(replay)


def replay(
    session: Annotated[Path, typer.Argument(help="a finished recording (.mcap)")],
    speed: Annotated[
        float,
        typer.Option(help="session seconds per real second; 0: as fast as possible", min=0),
    ] = 1.0,
    to_analysis: Annotated[
        bool, typer.Option("--to-analysis", metavar=FLAG,
                           help="after the replay, run `rig analyze` on it")
    ] = False,
    live: Annotated[
        bool | None,
        typer.Option("--live/--no-live", metavar=FLAG,
                     help="live view (default: on a terminal only)"),
    ] = None,
    force: Force = False,
) -> None:
    """Show a recorded session as it was recorded: rates, angle, displacement, rotations,
    the relay's duty, events and marks."""
    from rig.recording import read_session
    from rig.session.replay import replay_with_view

    if to_analysis:  # refused now rather than after the replay
        refuse_existing_outputs(default_analysis_folder(session), ANALYSIS_OUTPUTS, force)
    data = read_session(session)
    monitor, totals = replay_with_view(data, session.stem, speed or None, live)
    figures = monitor.snapshot()
    say(
        f"replayed {session}: {totals.encoder_samples} encoder and {totals.laser_samples} "
        f"laser samples, {totals.events} events, {figures.rotations} rotations"
    )
    if to_analysis:
        if importlib.util.find_spec("rig.commands.analyze") is None:
            say("rig analyze is not available in this installation", "yellow")
            raise typer.Exit(1)
        from rig.commands.analyze import analyze

        analyze(session, out=None, frequency=None, stop_position=None, settings=None, lyapunov=True,
                force=force)
