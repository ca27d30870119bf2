"""`rig info SESSION.mcap`: what a recording holds: streams, rates, duration, gaps, events,
metadata, attachments, and how well each device clock fitted the host clock."""

from __future__ import annotations

import datetime
import json
from pathlib import Path
from typing import Annotated, Any

import typer

from rig.commands._common import FLAG


def register(app: typer.Typer) -> None:
    app.command("info")(info)


def info(
    session: Annotated[Path, typer.Argument(help="a finished recording (.mcap)")],
    as_json: Annotated[bool, typer.Option(
        "--json", metavar=FLAG, help="print the summary as JSON")] = False,
) -> None:
    """Summarize a recording (a `.mcap.part` left by a crash needs `rig recover` first)."""
    from rig.recording import session_info

    summary = session_info(session)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, default=str))
        return
    _print_summary(summary)


def _print_summary(summary: dict[str, Any]) -> None:
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console()
    start = datetime.datetime.fromtimestamp(summary["start_time_ns"] / 1e9, datetime.UTC)
    console.print(
        f"[bold]{escape(str(summary['path']))}[/]  {summary['size_bytes'] / 1e6:.1f} MB, "
        f"{summary['chunks']} chunks"
    )
    console.print(
        f"start {start.isoformat(timespec='milliseconds')}  duration {summary['duration_s']:.3f} s"
    )

    streams = Table(
        title="streams (times in s from the start)", box=box.SIMPLE_HEAD, pad_edge=False
    )
    for column in ("stream", "samples", "Hz", "first", "last", "gaps", "gap s", "json"):
        streams.add_column(column, justify="right" if column != "stream" else "left", no_wrap=True)
    for name, stream in summary["streams"].items():
        streams.add_row(
            name,
            str(stream["samples"]),
            f"{stream['rate_hz']:.2f}",
            f"{stream['first_s']:.3f}",
            f"{stream['last_s']:.3f}",
            str(stream["gaps"]),
            f"{stream['gap_total_s']:.3f}",
            str(stream["json_messages"]),
        )
    console.print(streams)
    for name, stream in summary["streams"].items():
        for gap in stream["largest_gaps"]:
            console.print(
                f"  gap in {name}: {gap['duration_s'] * 1e3:.1f} ms at {gap['start_s']:.3f} s"
            )

    if summary["clock_fits"]:
        clocks = Table(
            title="clock sync (offline fit of device vs receive time)",
            box=box.SIMPLE_HEAD,
            pad_edge=False,
        )
        for column in ("stream", "skew ppm", "residual rms ms", "floor rms ms", "segments"):
            clocks.add_column(
                column, justify="right" if column != "stream" else "left", no_wrap=True
            )
        for name, fit in summary["clock_fits"].items():
            clocks.add_row(
                name,
                f"{fit['skew_ppm']:.1f}",
                f"{fit['residual_rms_ms']:.3f}",
                f"{fit['floor_rms_ms']:.3f}",
                f"{fit['segments']:.0f}",
            )
        console.print(clocks)

    kinds = ", ".join(f"{kind} ×{count}" for kind, count in summary["event_kinds"].items())
    console.print(f"events: {summary['events']}" + (f" ({kinds})" if kinds else ""))
    for name, record in summary["metadata"].items():
        metadata = Table(title=f"metadata: {escape(name)}", show_header=False)
        metadata.add_column("key")
        metadata.add_column("value", overflow="fold")
        for key, value in record.items():
            shown = value if len(value) <= 200 else value[:200] + " …"
            metadata.add_row(escape(key), escape(shown))  # TOML [sections], [units]: text
        console.print(metadata)
    if summary["attachments"]:
        attachments = Table(title="attachments")
        for column in ("name", "media type", "bytes"):
            attachments.add_column(column)
        for attachment in summary["attachments"]:
            attachments.add_row(
                escape(attachment["name"]), attachment["media_type"], str(attachment["bytes"])
            )
        console.print(attachments)
