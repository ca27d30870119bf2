"""`rig run --config SESSION.toml`: a lab session: connect, check, upload the waveform, switch
the output on, record with a live view, stop cleanly. The output goes off on every way out
(rig/session/README.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from rig.commands._common import (
    EXIT_BY_SIGNAL,
    EXIT_REFUSED,
    FLAG,
    describe_error,
    fail,
    say,
)

if TYPE_CHECKING:
    from rig.session.runner import SessionResult

# Exit codes: 0 the session ran its duration; 1 it stopped on a fault (data kept); 2 it was
# refused (config, thermal budget, busy solenoid, a waveform the generator cannot hold, an
# existing output file); 3 it ran its duration but an instrument was lost for a while and
# reconnected (the gaps are events); 128+N stopped by signal N (data kept).
EXIT_FAULT = 1
EXIT_INTERRUPTED = 3  # completed, but an instrument was lost for a while (the gaps are events)


def register(app: typer.Typer) -> None:
    app.command("run")(run)


def run(
    config: Annotated[Path, typer.Option("--config", "-c", help="session config TOML")],
    out: Annotated[
        Path | None, typer.Option(help="the recording (default: the config's output)")
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help="recording time from output-on [s] (default: the config's)", min=0),
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(help="twins only: plant time per real time (default: the config's)",
                     min=0.001, max=200),
    ] = None,
    state_dir: Annotated[
        Path | None, typer.Option(help="thermal budget state folder (default: the config's)")
    ] = None,
    live: Annotated[
        bool | None,
        typer.Option("--live/--no-live", metavar=FLAG,
                     help="live view (default: on a terminal only)"),
    ] = None,
) -> None:
    """Run one session and print where it was recorded. Type a note + Enter during the
    session to mark the moment; Ctrl-C stops it cleanly."""
    from rig.session.config import load_session_config
    from rig.session.runner import SessionRunner
    from rig.session.stopping import StopRequested
    from rig.session.thermal import SessionLockedError, ThermalBudgetError

    session = load_session_config(config)
    update: dict[str, object] = {}
    if out is not None:
        update["output"] = out
    if duration is not None:
        update["duration_s"] = duration
    if speed is not None:
        if session.twins is None:
            raise ValueError("--speed applies to twins only; this session has none")
        update["twins"] = session.twins_config.model_copy(update={"speed": speed})
    if state_dir is not None:
        update["thermal"] = session.thermal.model_copy(update={"state_dir": state_dir})
    session = session.model_validate(session.model_dump() | update)
    runner = SessionRunner(session, config_text=config.read_text(encoding="utf-8"), live=live)
    try:
        result = runner.run()
    except (ThermalBudgetError, SessionLockedError, ValueError, FileExistsError) as error:
        fail(describe_error(error), EXIT_REFUSED, "refused")
    except StopRequested as error:
        say(str(error), "yellow", "stopped before recording")
        raise typer.Exit(EXIT_BY_SIGNAL.get(runner.stop_signal or "", EXIT_FAULT)) from error
    except Exception as error:  # an instrument failed during set-up: say it plainly
        fail(describe_error(error), EXIT_FAULT, "session failed")
    _report(result)
    if result.faults:
        raise typer.Exit(EXIT_FAULT)
    if result.signal_name is not None:
        raise typer.Exit(EXIT_BY_SIGNAL.get(result.signal_name, EXIT_FAULT))
    if result.interruptions:
        raise typer.Exit(EXIT_INTERRUPTED)


def _report(result: SessionResult) -> None:
    style = "green" if result.completed else "yellow"
    say(f"recorded {result.path}", style, result.stop_reason)
    for name, count in result.samples.items():
        noise = ""
        if result.bursts.get(name):
            noise = (
                f", {result.bursts[name]} corruption bursts"
                f" ({result.inserted_bytes.get(name, 0)} bytes of noise)"
            )
        say(f"  {name}: {count} samples, {result.dropped.get(name, 0)} dropped{noise}")
    say(f"  rotations: {result.rotations}")
    if result.output_off_confirmed is True:
        say("  output off: confirmed by the relay signal")
    elif result.output_off_confirmed is None:
        say("  output off: sent, not confirmed (no relay signal to watch)", "yellow")
    for interruption in result.interruptions:
        say(interruption, "yellow", "  interrupted")
    for fault in result.faults:
        say(fault, "bold red", "  fault")
    typer.echo(str(result.path))
