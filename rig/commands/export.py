"""`rig export SESSION.mcap --format csv|npz -o OUT`: the recorded streams for other tools."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from rig.commands._common import Force, refuse_existing_file, refuse_existing_outputs

CSV_OUTPUTS = ("*.csv", "metadata.json")  # what an export writes into its folder


def register(app: typer.Typer) -> None:
    app.command("export")(export)


def export(
    session: Annotated[Path, typer.Argument(help="a finished recording (.mcap)")],
    out: Annotated[
        Path, typer.Option("-o", "--out", help="csv: a directory; npz: the archive file")
    ],
    fmt: Annotated[
        Literal["csv", "npz"], typer.Option("--format", "-f", help="csv or npz")
    ] = "csv",
    force: Force = False,
) -> None:
    """Write each stream (time in s from the start, raw and synchronized times, values),
    the events and the metadata."""
    from rig.recording import export_session

    if fmt == "csv":
        refuse_existing_outputs(out, CSV_OUTPUTS, force)
    else:
        refuse_existing_file(out, force)
    written = export_session(session, out, fmt)
    for path in written:
        typer.echo(str(path))
