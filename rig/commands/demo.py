"""`rig demo`: a simulated lab day end to end on the twins, no hardware. Each step is the
command a user would type, run as a separate process, so the demo exercises exactly what
the README shows."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import Force, console, refuse_existing_outputs, say

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
# The twins flick the pendulums this long after output-on (configs/twins.toml); the prediction
# starts from the state measured a second after it.
PREDICT_AFTER_ON_S = 4.0
DEMO_OUTPUTS = ("session.mcap", "waveform.png", "export", "analysis", "simulation")


def _steps(out: Path, duration: float) -> list[tuple[str, list[str]]]:
    """The demo's commands; each that writes replaces the demo's earlier output (the demo
    refuses to start on an earlier one without --force)."""
    session = out / "session.mcap"
    return [
        ("look at the switching waveform before uploading it",
         ["waveform", "square:4,points_per_period=6", "--preview", str(out / "waveform.png"),
          "--force"]),
        ("record a session on the twins: connect, upload, output on, record, output off",
         ["run", "--config", str(CONFIGS / "session-twin-periodic.toml"), "--out", str(session),
          "--duration", str(duration), "--state-dir", str(out / "thermal-state"),
          "--no-live"]),
        ("what was recorded", ["info", str(session)]),
        ("export it for a spreadsheet", ["export", str(session), "--format", "csv", "-o",
                                         str(out / "export"), "--force"]),
        ("analyse it: regime, spectra, Poincaré section, Lyapunov exponent",
         ["analyze", str(session), "--out", str(out / "analysis"), "--force"]),
        ("the model's prediction of the same session, from the state measured after the "
         "flick, with its waveform as it played",
         ["simulate", "--config", str(CONFIGS / "rig-45deg.toml"), "--session", str(session),
          "--after-on", f"{PREDICT_AFTER_ON_S:g}", "--out", str(out / "simulation"),
          "--force"]),
    ]


def demo(
    out: Annotated[Path, typer.Option(help="folder for everything the demo writes")] = Path(
        "demo-output"),
    duration: Annotated[float, typer.Option(
        min=PREDICT_AFTER_ON_S + 2.0, help="recording time from output-on [s]")] = 20.0,
    force: Force = False,
) -> None:
    """Run a whole simulated lab day: waveform preview, a recorded session on the twins, info,
    export, analysis and the model's prediction, each as the command a user would type."""
    refuse_existing_outputs(out, DEMO_OUTPUTS, force)
    out.mkdir(parents=True, exist_ok=True)
    (out / "session.mcap").unlink(missing_ok=True)  # a recording is never overwritten
    for number, (what, arguments) in enumerate(_steps(out, duration), start=1):
        console.rule(f"[bold]{number}. {what}")
        say(f"$ rig {' '.join(arguments)}", "dim")
        started = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "rig.cli", *arguments], check=False)
        if done.returncode != 0:
            console.print(f"[bold red]step {number} failed (exit {done.returncode})")
            raise typer.Exit(done.returncode)
        console.print(f"[green]done in {time.monotonic() - started:.1f} s")
    console.rule("[bold green]lab day complete")
    say(f"everything is in {out}/")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
