"""`rig analyze SESSION`: the thesis's figure panels and a JSON summary of one session."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import FLAG, Force, refuse_existing_outputs

ANALYSIS_OUTPUTS = ("?_*.png", "summary.json")  # the panels (a_time_history.png...), summary


def default_analysis_folder(session: Path) -> Path:
    return session.with_name(f"{session.stem}-analysis")


def register(app: typer.Typer) -> None:
    app.command("analyze")(analyze)


def analyze(
    session: Annotated[Path, typer.Argument(help="a recording (.mcap) or simulation (.npz)")],
    out: Annotated[
        Path | None, typer.Option(help="output directory (default: SESSION-analysis)")
    ] = None,
    frequency: Annotated[
        float | None, typer.Option(help="forcing frequency [Hz]; default: from the switching")
    ] = None,
    stop_position: Annotated[
        float | None, typer.Option(help="height of the solenoid's stop [m], to count impacts")
    ] = None,
    settings: Annotated[
        Path | None, typer.Option(help="TOML file of analysis settings (AnalysisSettings)")
    ] = None,
    lyapunov: Annotated[bool, typer.Option(
        metavar=FLAG, help="estimate the largest Lyapunov exponent")] = True,
    force: Force = False,
) -> None:
    """Classify the regime, draw the panels (time history, displacement, phase plane,
    spectrum, Poincaré section, Lyapunov divergence) and write summary.json."""
    from rig.analysis.figures import write_panels
    from rig.analysis.report import analyze as run_analysis
    from rig.analysis.series import series_from_file
    from rig.analysis.settings import AnalysisSettings
    from rig.config.loading import load_toml_config

    directory = out or default_analysis_folder(session)
    refuse_existing_outputs(directory, ANALYSIS_OUTPUTS, force)
    chosen = load_toml_config(settings, AnalysisSettings) if settings else AnalysisSettings()
    series = series_from_file(session, chosen)
    result = run_analysis(series, frequency, chosen, stop_position, lyapunov)
    panels = write_panels(result, directory, title=session.stem)
    summary = {
        "session": str(session),
        **result.summary,
        "panels": [path.name for path in panels],
    }
    (directory / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    typer.echo(json.dumps(summary, indent=2))
    typer.echo(f"wrote {len(panels)} panels and summary.json to {directory}", err=True)
