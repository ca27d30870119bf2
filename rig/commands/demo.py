"""`rig demo`: a simulated lab day end to end on the twins, no hardware. Each step is the
command a user would type, run as a separate process, so the demo exercises exactly what
the README shows; one step kills a session's runner as a crash would, and shows the guardian
switching the generator twin off."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import Force, console, refuse_existing_outputs, say
from rig.commands.recover import EXIT_RECOVERED_WITH_LOSS

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
# The twins flick the pendulums this long after output-on (configs/twins.toml); the prediction
# starts from the state measured a second after it.
PREDICT_AFTER_ON_S = 4.0
DEMO_OUTPUTS = (
    "session.mcap", "waveform.png", "export", "analysis", "simulation", "killed.mcap",
    "killed.mcap.part",
)
RIG = [sys.executable, "-m", "rig.cli"]
# Exit codes that are the story, not a failure: a killed session's file lost what its writer
# held since the last flush, and `rig recover` says so with its own code.
EXPECTED_EXIT_CODES = {"recover": (0, EXIT_RECOVERED_WITH_LOSS)}
OFF_LIMIT_S = 2.0  # the guardian's promise: output off this soon after the runner died
PROCESS_END_TIMEOUT_S = 30.0


def _killed_session(out: Path) -> list[str]:
    return ["run", "--config", str(CONFIGS / "session-twin-periodic.toml"), "--out",
            str(out / "killed.mcap"), "--duration", "60", "--state-dir",
            str(out / "thermal-state"), "--no-live"]


def _kill_a_runner(out: Path) -> int:
    """Start a session, SIGKILL its runner once the output is on, and show from the generator
    twin's own log when its output went off (the guardian's doing) and that the twins'
    process then ends by itself. Returns an exit code."""
    from rig.commands.recover import EXIT_RECOVERED_WITH_LOSS
    from rig.session.runner import TWINS_LOG
    from sim_devices.twin_process import output_changes

    log = out / "thermal-state" / TWINS_LOG
    seen = len(output_changes(log))
    runner = subprocess.Popen([*RIG, *_killed_session(out)], stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not any(on for on, _ in output_changes(log)[seen:]):
        if runner.poll() is not None or time.monotonic() > deadline:
            console.print("[bold red]the session never switched the output on")
            return 1
        time.sleep(0.05)
    time.sleep(2.0)
    console.print(f"[dim]$ kill -9 {runner.pid}   # the runner dies with the output on")
    written = log.stat().st_size  # the twins' log so far; their end comes after
    killed_ns = time.monotonic_ns()
    runner.kill()
    runner.wait()
    while not (offs := [ns for on, ns in output_changes(log)[seen:] if not on and ns > killed_ns]):
        if time.monotonic_ns() - killed_ns > 10e9:
            console.print("[bold red]the generator twin's output is still on 10 s after the kill")
            return 1
        time.sleep(0.01)
    delay_s = (offs[0] - killed_ns) * 1e-9
    good = delay_s < OFF_LIMIT_S
    console.print(
        f"[{'green' if good else 'bold red'}]generator twin: output off {delay_s * 1000:.0f} ms "
        f"after SIGKILL of the runner[/] (switched off by the guardian; required < "
        f"{OFF_LIMIT_S:.0f} s; log: {log})"
    )
    deadline = time.monotonic() + PROCESS_END_TIMEOUT_S
    while b": stopped" not in log.read_bytes()[written:]:
        if time.monotonic() > deadline:
            console.print("[bold red]the twins' process did not end by itself")
            return 1
        time.sleep(0.1)
    console.print("the guardian and the twins' process then ended by themselves")
    if not good:
        return 1
    recover = ["recover", str(out / "killed.mcap.part")]
    say(f"$ rig {' '.join(recover)}", "dim")
    code = subprocess.run([*RIG, *recover], check=False).returncode
    # A killed runner's last unflushed moment is lost: "recovered with loss" is the expected end.
    return 0 if code in (0, EXIT_RECOVERED_WITH_LOSS) else code


def _steps(out: Path, duration: float) -> list[tuple[str, list[str] | Callable[[], int]]]:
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
        ("a crash: SIGKILL of a session's runner; its guardian switches the output off, and "
         "what it had recorded is made a valid file",
         lambda: _kill_a_runner(out)),
    ]


def demo(
    out: Annotated[Path, typer.Option(help="folder for everything the demo writes")] = Path(
        "demo-output"),
    duration: Annotated[float, typer.Option(
        min=PREDICT_AFTER_ON_S + 2.0, help="recording time from output-on [s]")] = 20.0,
    force: Force = False,
) -> None:
    """Run a whole simulated lab day: waveform preview, a recorded session on the twins, info,
    export, analysis, the model's prediction, and a crash (SIGKILL of a session's runner: the
    guardian switches the generator twin off) with its recovery, each as the command a user
    would type."""
    refuse_existing_outputs(out, DEMO_OUTPUTS, force)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("session.mcap", "killed.mcap", "killed.mcap.part"):
        (out / name).unlink(missing_ok=True)  # a recording is never overwritten
    for number, (what, step) in enumerate(_steps(out, duration), start=1):
        console.rule(f"[bold]{number}. {what}")
        arguments = _killed_session(out) if callable(step) else step
        say(f"$ rig {' '.join(arguments)}{' &' if callable(step) else ''}", "dim")
        started = time.monotonic()
        code = step() if callable(step) else subprocess.run([*RIG, *step], check=False).returncode
        if code not in EXPECTED_EXIT_CODES.get(arguments[0], (0,)):
            console.print(f"[bold red]step {number} failed (exit {code})")
            raise typer.Exit(code)
        console.print(f"[green]done in {time.monotonic() - started:.1f} s")
    console.rule("[bold green]lab day complete")
    say(f"everything is in {out}/")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
