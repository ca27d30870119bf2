"""`rig recover SESSION.mcap.part [-o OUT]`: rebuild a valid, indexed recording from one whose
writer died (SIGKILL, power cut), and say what was recovered and what was lost.
Exit code 0: nothing lost; 3: recovered with loss; 1: nothing recoverable."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import Force, fail, refuse_existing_file

EXIT_NOTHING_RECOVERED = 1
EXIT_RECOVERED_WITH_LOSS = 3


def register(app: typer.Typer) -> None:
    app.command("recover")(recover)


def recover(
    part: Annotated[Path, typer.Argument(help="the unfinished recording (.mcap.part)")],
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="output [default: the name without .part]")
    ] = None,
    force: Force = False,
) -> None:
    """Copy every complete record into a new file with fresh indexes."""
    from rig.recording import RecoveryError, recover_session
    from rig.recording.recover import default_output_path

    if not part.is_file():
        raise FileNotFoundError(f"{part}: no such recording")
    refuse_existing_file(out or default_output_path(part), force)
    try:
        report = recover_session(part, out, replace=force)
    except RecoveryError as error:
        fail(str(error), EXIT_NOTHING_RECOVERED, "nothing recovered")
    for line in report.lines():
        typer.echo(line)
    if not report.lossless:
        raise typer.Exit(code=EXIT_RECOVERED_WITH_LOSS)
