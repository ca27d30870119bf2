"""`rig sim`: start the simulated instruments (the twins) and keep them running, so any program
can talk to them as it would to the rig: two serial ports and a VISA resource."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from rig.commands._common import Force, console, refuse_existing_file


def register(app: typer.Typer) -> None:
    app.command("sim")(sim)


def sim(
    config: Annotated[Path, typer.Option("--config", "-c", help="twins config TOML")] = Path(
        "configs/twins.toml"
    ),
    speed: Annotated[
        float | None,
        typer.Option(help="plant time per real time (default: the config's)", min=0.001, max=200),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="noise and jitter seed (default: config's)")] = (
        None
    ),
    run_dir: Annotated[
        Path | None,
        typer.Option(help="folder for the ports' stable symlinks (default: a temporary folder)"),
    ] = None,
    endpoints: Annotated[
        Path | None, typer.Option(help="also write the ports and resource to this JSON file")
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help="stop after this many seconds of real time (default: Ctrl-C)", min=0),
    ] = None,
    force: Force = False,
) -> None:
    """Start the twins: an Arduino and an ILD1700 on pseudo-terminals and a Wavetek 75 on a
    VISA TCPIP socket, backed by the rig model. Prints where they are; runs until Ctrl-C."""
    import json
    import signal
    import time

    from sim_devices.config import load_twins_config
    from sim_devices.twin_rig import TwinRig

    if endpoints is not None:
        refuse_existing_file(endpoints, force)
    twins_config = load_twins_config(config)
    twins = TwinRig(twins_config, speed=speed, seed=seed, run_dir=run_dir)
    info = {
        "encoder_port": twins.encoder_port,
        "encoder_protocol": twins_config.encoder.protocol,
        "laser_port": twins.laser_port,
        "awg_resource": twins.awg_resource,
        "speed": twins.clock.speed,
        "seed": twins.seed,
    }
    out = Console(highlight=False)
    with twins:
        if endpoints is not None:  # written whole, then renamed: a reader never sees half
            partial = endpoints.with_name(endpoints.name + ".partial")
            partial.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
            partial.replace(endpoints)
        out.print(f"encoder  {info['encoder_port']}  ({info['encoder_protocol']})")
        out.print(f"laser    {info['laser_port']}  (ILD1700)")
        out.print(f"awg      {info['awg_resource']}  (Wavetek 75, pyvisa '@py')")
        out.print(f"speed {info['speed']:g}x, seed {info['seed']}; Ctrl-C stops", style="dim")
        started = time.monotonic()
        signal.signal(signal.SIGTERM, _stop_on_sigterm)  # a runner's terminate() cleans up too
        try:
            while duration is None or time.monotonic() - started < duration:
                time.sleep(0.2)
                twins.check()
        except KeyboardInterrupt:
            console.print("stopping the twins")


def _stop_on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
