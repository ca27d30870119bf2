"""`rig import legacy ...` and `rig import csv ...`: measurements made without rig turned
into sessions (MCAP), ready for `rig identify` and `rig analyze`."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Annotated, Literal

import typer

from rig.commands._common import Force, refuse_existing_file, say

import_app = typer.Typer(help="Turn legacy captures or CSV records into sessions (MCAP).",
                         no_args_is_help=True)


def register(app: typer.Typer) -> None:
    app.add_typer(import_app, name="import")


@import_app.command("legacy")
def legacy(
    out: Annotated[Path, typer.Option("-o", "--out", help="session to write (.mcap)")],
    rig: Annotated[Path, typer.Option(help="rig config (TOML) the session belongs to")],
    arduino: Annotated[Path | None, typer.Option(
        help="the Arduino's text capture (thesis sketch, table A.7)")] = None,
    laser: Annotated[Path | None, typer.Option(help="the ILD1700's raw binary bytes")] = None,
    waveform: Annotated[Path | None, typer.Option(
        help="the generator's point file (thesis `L%5.0f,` text)")] = None,
    point_rate: Annotated[float | None, typer.Option(
        help="point rate of the waveform [points/s] (needed with --waveform)")] = None,
    laser_config: Annotated[Path | None, typer.Option(
        help="instrument config of the laser (measuring range, valid digits) [default: "
        "configs/instruments/ild1700.toml if present]")] = None,
    laser_range_mm: Annotated[float | None, typer.Option(
        help="measuring range of the laser [mm] (overrides the config)")] = None,
    laser_zero_mm: Annotated[float | None, typer.Option(
        help="laser reading from the start of its range at the support's rest [mm]; default: "
        "the median of the first second")] = None,
    laser_rate: Annotated[float, typer.Option(
        help="values per second in the laser capture [Hz]")] = 2500.0,
    laser_direction: Annotated[int, typer.Option(
        help="+1 if the reading grows as the support goes up, -1 if it shrinks")] = 1,
    max_offset: Annotated[float, typer.Option(
        help="largest start-time difference between the two captures searched [s]")] = 30.0,
    offset: Annotated[float | None, typer.Option(
        help="how much later the Arduino capture started than the laser's [s], when known "
        "(to within 50 ms); the alignment refines it [default: searched]")] = None,
    relay: Annotated[str | None, typer.Option(
        help="the relay's kind when known: ideal (stops when commanded off) or current-zero "
        "(a thyristor or zero-crossing SSR: stops at the current's next zero) [default: told "
        "from the data]")] = None,
    arduino_clock_ppm: Annotated[float | None, typer.Option(
        help="how fast the board's clock runs [ppm], for an Arduino capture alone; an import "
        "with the laser capture measures it (arduino_clock_ppm) [default: taken as exact]")]
        = None,
    force: Force = False,
) -> None:
    """Import the thesis's captures (either alone, or both; both are aligned on one clock
    and the offset is reported with its uncertainty)."""
    for path in (arduino, laser, waveform):
        if path is not None and not path.is_file():
            raise FileNotFoundError(f"{path}: no such file")
    refuse_existing_file(out, force)
    from drivers.ild1700 import ILD1700Config, load_ild1700_config
    from rig.identify.effects.configured import load_rig
    from rig.identify.imports import LaserSettings, import_legacy
    from rig.recording import write_session
    from rig.waveforms import read_point_file

    config = load_rig(rig)
    if laser_direction not in (1, -1):
        raise ValueError("--laser-direction must be 1 or -1")
    if waveform is not None and point_rate is None:
        raise ValueError("--waveform needs --point-rate (the point file does not store it)")
    default_config = Path("configs/instruments/ild1700.toml")
    if laser_config is not None:
        instrument = load_ild1700_config(laser_config)
    elif default_config.exists():
        instrument = load_ild1700_config(default_config)
    else:
        instrument = ILD1700Config()
    settings = LaserSettings(
        measuring_range_mm=laser_range_mm or instrument.measuring_range_mm,
        rate_hz=laser_rate, zero_mm=laser_zero_mm, direction=laser_direction,
        smr_first_valid=instrument.smr_first_valid,
        emr_last_valid=instrument.emr_last_valid)

    points = read_point_file(waveform, point_rate) if waveform is not None else None
    data, report, alignment = import_legacy(
        arduino, laser, settings, points, max_offset,
        arduino_clock_ppm=arduino_clock_ppm, offset_s=offset, relay=relay)
    sources = {k: str(v) for k, v in (("arduino", arduino), ("laser", laser),
                                      ("waveform", waveform)) if v is not None}
    write_session(out, data, {"rig": config.name, **{f"file_{k}": v for k, v in
                                                    sources.items()}}, replace=force)
    if alignment is not None:
        say(
            f"offset between the captures: {1e3 * alignment.offset_s:.3f} ± "
            f"{1e3 * alignment.offset_stderr_s:.3f} ms at Arduino time "
            f"{alignment.reference_time_s:.2f} s; the Arduino's clock runs "
            f"{alignment.arduino_clock_ppm:+.0f} ± {alignment.rate_stderr_ppm:.0f} ppm")
    for key, value in report.notes.items():
        shown = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)
        say(f"{key}: {shown}")
    say(f"wrote {out}")


@import_app.command("csv")
def csv(
    file: Annotated[Path, typer.Argument(help="CSV file (a header row unless --no-header)")],
    out: Annotated[Path, typer.Option("-o", "--out", help="session to write (.mcap)")],
    time_col: Annotated[str | None, typer.Option(
        help="the time column, by header name or by number from 1 (or give --sample-rate)")]
        = None,
    angle_col: Annotated[str | None, typer.Option(
        help="the angle column, by header name or by number from 1")] = None,
    angle_unit: Annotated[str, typer.Option(
        help="rad, deg or counts:N (an encoder's counts, N per revolution)")] = "rad",
    displacement_col: Annotated[str | None, typer.Option(
        help="the displacement column, by header name or by number from 1")] = None,
    displacement_unit: Annotated[Literal["m", "mm"], typer.Option(help="m or mm")] = "m",
    time_unit: Annotated[Literal["s", "ms", "us"], typer.Option(help="s, ms or us")] = "s",
    sample_rate: Annotated[float | None, typer.Option(
        help="no time column: the samples are evenly spaced at this rate [Hz]")] = None,
    skip_rows: Annotated[int, typer.Option(
        help="lines before the header row (or before the data with --no-header), e.g. a "
        "logger's settings")] = 0,
    header: Annotated[bool, typer.Option(
        "--header/--no-header", help="whether the first row read names the columns")] = True,
    force: Force = False,
) -> None:
    """Import a plain record: a time column (or a fixed sample rate) and an angle (or a
    displacement) column. Non-numeric lines after the data (a logger's `Done`) are left
    out; jumps in time split the record into segments, each fitted on its own."""
    from rig.identify.imports import import_csv
    from rig.recording import write_session

    if not file.exists():
        raise FileNotFoundError(f"{file}: no such file")
    refuse_existing_file(out, force)
    imported = import_csv(file, time_col, angle_col, angle_unit, displacement_col,
                          displacement_unit, time_unit, sample_rate, skip_rows, header)
    write_session(out, imported.data, replace=force)
    stream = imported.data.angle or imported.data.displacement
    assert stream is not None
    say(f"{len(stream.time)} samples over {stream.time[-1]:.3f} s")
    segments = imported.notes.get("segments")
    if isinstance(segments, list):
        gaps = [b[0] - a[1] for a, b in itertools.pairwise(segments)]
        say(f"{len(segments)} segments, split at gaps of {min(gaps):.3g}-{max(gaps):.3g} s "
            "(each is fitted on its own states)")
    if "trailer_left_out" in imported.notes:
        say("left out after the data: "
            + json.dumps(imported.notes["trailer_left_out"], ensure_ascii=False))
    say(f"wrote {out}")
