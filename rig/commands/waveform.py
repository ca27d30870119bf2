"""`rig waveform SPEC`: build a switching waveform, describe it, preview it, write its points."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from rig.commands._common import Force, refuse_existing_file

if TYPE_CHECKING:
    from rig.waveforms import SwitchingWaveform

# Kept in step with rig.waveforms.DEFAULT_MEMORY_POINTS (a test checks); a literal here so the
# help does not import the package.
_DEFAULT_MEMORY = 2048

# Rich renders the help: a newline breaks the line, so each paragraph or list item is one
# string here, and escape() keeps the [optional] brackets from being read as markup.
_HELP = "\n\n".join(
    [
        "Build a switching waveform from SPEC, print its points, point rate, period, duty and "
        "edges per second, and optionally draw it or write it as a thesis point file "
        "(L%5.0f, per point; 1000 on, 0 off). Refuses a waveform that does not fit the "
        "generator memory.",
        "SPEC is KIND[:ARGS][@RATE]. ARGS are name=value pairs separated by commas (the first "
        "values may be positional); @RATE is the point rate [points/s]. Join parts with + to "
        "play them one after another (they share one point rate).",
        "\n".join(
            [
                "- square:FREQ[,duty=D][,points_per_period=N][,cycles=C][@RATE]   FREQ [Hz]",
                "- stochastic[:seed=S][,points=N][,threshold=T][@RATE]   thesis: uniform > 0.5",
                "- random-intervals:MEAN_ON,MEAN_OFF[,seed=S][,points=N][@RATE]   means [s]",
                "- chaotic[:points=N][,omega=W][,points_per_forcing_period=P]"
                "[,variable=velocity][@RATE]   thesis eq. 3.1 Duffing, on where x > 0",
                "- file:PATH@RATE   a thesis point file",
                "- thesis[@RATE]   756 periodic points (3 on, 3 off), then 1240 chaotic",
            ]
        ),
        "Examples: square:4 | square:4,duty=0.3 | square:4@100 | chaotic | stochastic:seed=3 | "
        "file:points.txt@500 | square:4,points_per_period=6,cycles=126+chaotic",
        "Defaults: point rate 24 points/s (square: the rate that makes the frequency exact); "
        "stochastic and random-intervals 2001 points, chaotic 1240.",
    ]
)


def register(app: typer.Typer) -> None:
    app.command("waveform", help=escape(_HELP))(waveform)


def waveform(
    spec: Annotated[str, typer.Argument(help="the waveform, e.g. square:4,duty=0.3 (see above)")],
    preview: Annotated[
        Path | None, typer.Option(help="write a plot of the waveform to this PNG")
    ] = None,
    write_points: Annotated[
        Path | None, typer.Option(help="write the thesis point file (L%5.0f, per point)")
    ] = None,
    memory: Annotated[
        int,
        typer.Option(
            min=1, help=escape("generator memory [points] (Wavetek 75: 2048 or 2096, UNCERTAIN)")
        ),
    ] = _DEFAULT_MEMORY,
    preview_seconds: Annotated[
        float | None,
        typer.Option(help="seconds shown by --preview (default: whole periods, at least 2 s)"),
    ] = None,
    force: Force = False,
) -> None:
    from rig.waveforms import parse_waveform_spec, require_fits_memory, write_point_file

    for path in (write_points, preview):
        if path is not None:
            refuse_existing_file(path, force)
    built = parse_waveform_spec(spec).build()
    require_fits_memory(built, memory)
    _print_summary(built, memory)
    if write_points is not None:
        write_point_file(write_points, built)
        typer.echo(f"wrote {built.n_points} points to {write_points}", err=True)
    if preview is not None:
        from rig.waveforms.plots import draw_preview

        draw_preview(built, preview, preview_seconds)
        typer.echo(f"wrote preview to {preview}", err=True)


def _print_summary(built: SwitchingWaveform, memory: int) -> None:
    rows = [
        ("waveform", built.label),
        ("points", f"{built.n_points} (memory {memory})"),
        ("point rate", f"{built.point_rate:g} points/s"),
        ("period", f"{built.period:.6g} s"),
        ("duty", f"{built.duty:.6g}"),
        ("edges per second", f"{built.edges_per_second:.6g}"),
        ("edges per period", f"{built.edges_per_period}"),
    ]
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        typer.echo(f"{name:<{width}}  {value}")
