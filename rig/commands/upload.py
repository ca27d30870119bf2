"""`rig upload WAVEFORM`: the thesis's NI MAX step on its own: check a switching waveform
against the generator's memory and point-rate range and the solenoid's thermal budget, show a
preview, write it to the Wavetek 75 with progress and Execute. The output is switched off
first and stays off."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from rig.commands._common import FLAG, Force, console, refuse_existing_file, say

if TYPE_CHECKING:
    from rig.waveforms import SwitchingWaveform

PREVIEW_POINTS = 96  # points shown in the terminal preview


def register(app: typer.Typer) -> None:
    app.command("upload")(upload)


def upload(
    waveform: Annotated[
        str,
        typer.Argument(
            help=escape(
                "the waveform: a spec (square:4, chaotic, file:points.txt@24; see "
                "`rig waveform --help`)"
            )
        ),
    ],
    generator: Annotated[
        Path | None,
        typer.Option(help="Wavetek 75 config TOML (default: the session's, else built-in)"),
    ] = None,
    resource: Annotated[
        str | None,
        typer.Option(help="VISA resource, e.g. GPIB0::9::INSTR or the one `rig sim` prints"),
    ] = None,
    session: Annotated[
        Path | None,
        typer.Option(help="a session config: its generator and thermal budget are used"),
    ] = None,
    preview: Annotated[Path | None, typer.Option(help="also draw the waveform to this PNG")] = None,
    check_only: Annotated[
        bool, typer.Option(metavar=FLAG, help="run the checks and the preview, send nothing")
    ] = False,
    force: Force = False,
) -> None:
    """Check, preview and upload a switching waveform; the output stays off."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from drivers.wavetek75 import Wavetek75, Wavetek75Config, load_wavetek75_config
    from rig.session.config import TWIN, load_session_config
    from rig.session.output import GeneratorLink
    from rig.session.thermal import ThermalBudget, ThermalConfig
    from rig.session.upload import check_upload, upload_waveform
    from rig.waveforms import parse_waveform_spec

    if preview is not None:
        refuse_existing_file(preview, force)
    built = parse_waveform_spec(waveform).build()
    thermal = ThermalConfig()
    config = Wavetek75Config()
    if session is not None:
        loaded = load_session_config(session)
        thermal, config = loaded.thermal, loaded.generator_config
    if generator is not None:
        config = load_wavetek75_config(generator)
    if resource is not None:
        config = config.model_copy(update={"resource": resource})
    if config.resource == TWIN:
        raise ValueError(
            "resource 'twin': start the twins with `rig sim` and pass --resource with the "
            "VISA resource it prints (an upload alone does not keep twins running)"
        )
    _describe(built)
    budget = ThermalBudget(thermal, label="rig", duty=built.duty)
    budget.check_waveform(built.levels, built.point_rate)
    available = budget.available_on_s()
    shown = "unlimited" if math.isinf(available) else f"{available / 60:.1f} min"
    say(f"thermal budget ({budget.describe()}): output-on allowed now {shown}")
    link = GeneratorLink(Wavetek75(config))
    check = check_upload(built, link.generator.capabilities())
    uncertain = " (UNCERTAIN)" if check.memory_uncertain else ""
    say(
        f"fits the generator: {built.n_points} of {check.memory_points} points"
        f"{uncertain}, {built.point_rate:g} points/s within "
        f"{check.point_rate_range_hz[0]:g}..{check.point_rate_range_hz[1]:g}"
    )
    if preview is not None:
        from rig.waveforms.plots import draw_preview  # as `rig waveform --preview`

        draw_preview(built, preview)
        say(f"wrote preview to {preview}")
    if check_only:
        return
    link.generator.open()
    try:
        with Progress(
            TextColumn("uploading"), BarColumn(), MofNCompleteColumn(), console=console
        ) as bar:
            task = bar.add_task("points", total=built.n_points)
            report = upload_waveform(
                link, built, progress=lambda sent, _total: bar.update(task, completed=sent)
            )
    finally:
        link.generator.close()
    say(
        f"uploaded {report.points} points in {report.chunks} messages ({report.bytes_sent} bytes) "
        f"to {config.resource}; point rate {built.point_rate:g} points/s; output off"
    )
    if report.verified is None:
        say(report.note, "yellow")


def _describe(built: SwitchingWaveform) -> None:
    from rig.session.thermal import longest_on_run_s

    longest = longest_on_run_s(built.levels, built.point_rate)
    say(
        f"{built.label or 'waveform'}: {built.n_points} points at {built.point_rate:g} points/s,"
        f" period {built.period:.6g} s, duty {built.duty:.3f}, longest on {longest:.3g} s"
    )
    shown = built.levels[:PREVIEW_POINTS]
    line = "".join("█" if level else "▁" for level in shown)
    more = f" … (+{built.n_points - len(shown)} points)" if built.n_points > len(shown) else ""
    say(line + more, "cyan")
