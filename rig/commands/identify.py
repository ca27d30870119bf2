"""`rig identify SESSION.mcap ... --experiment E --rig CONFIG --report DIR`: fit the model to
measured sessions, add the effects the data support, and report what is left."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, cast, get_args

import typer

from rig.commands._common import Force, console, refuse_existing_outputs, say

REPORT_OUTPUTS = ("report.md", "report.json", "fit.png", "residual_*.png", "candidates.png",
                  "free_run.png", "rig.toml")
# As rig.identify's EXPERIMENTS (a test checks), spelt here so the help needs no import.
Experiment = Literal["free-decay", "free-vibration", "driven"]
EXPERIMENT_HELP = "free-decay (support clamped), free-vibration (pendulums removed) or driven"


def register(app: typer.Typer) -> None:
    app.command("identify")(identify)


def _values(pairs: list[str]) -> dict[str, float]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"--set expects NAME=VALUE, got {pair!r}")
        out[name.strip()] = float(value)
    return out


def session_names(paths: list[Path]) -> list[str]:
    """Short names that tell the sessions apart: the file stems, with as many parent
    folders as needed when stems repeat (`5V/session`, `7V/session`)."""
    for depth in range(1, max(len(p.parts) for p in paths) + 1):
        names = ["/".join(p.with_suffix("").parts[-depth:]) for p in paths]
        if len(set(names)) == len(names):
            return names
    raise ValueError("the same session is given twice")


def identify(
    sessions: Annotated[list[Path], typer.Argument(help="recorded sessions (.mcap)")],
    experiment: Annotated[Experiment, typer.Option(help=EXPERIMENT_HELP)],
    report: Annotated[Path, typer.Option(help="directory for report.md, report.json, plots")],
    rig: Annotated[Path | None, typer.Option(
        help="rig config (TOML) to start from: configs/rig-*.toml, or the DIR/rig.toml of an "
        "earlier identification (its values and effects kept); leave out for the free decay "
        "of a plain pendulum")] = None,
    free: Annotated[list[str] | None, typer.Option(
        help="also fit this model parameter (repeatable), e.g. circuit.resistance")] = None,
    fix: Annotated[list[str] | None, typer.Option(
        help="hold this parameter at its config value (repeatable)")] = None,
    set_value: Annotated[list[str] | None, typer.Option(
        "--set", help="set a model value first, NAME=VALUE (repeatable), e.g. "
        "supply.voltage=18")] = None,
    settings: Annotated[Path | None, typer.Option(
        help="TOML file of identification settings (IdentifySettings)")] = None,
    point_rate: Annotated[float | None, typer.Option(
        help="the switching waveform's point rate [points/s], to place its edges exactly")]
        = None,
    clock: Annotated[str, typer.Option(
        help="sample times: 'refit' (the clock fitted offline over each whole session, from "
        "the stored device and receive times) or 'recorded' (the online fit's, which wanders "
        "while it warms up: a residual no model term has)")] = "refit",
    force: Force = False,
) -> None:
    """Identify a model from sessions of one experiment and write DIR/report.md and
    DIR/report.json (parameters with standard errors, effects added, errors before and
    after on fit and held-out data, what is left unexplained) and DIR/rig.toml (the
    identified model as a rig config, for rig simulate, rig sweep, the twins and the next
    identification's --rig); --force to replace those of an earlier run."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from rig.config.loading import load_toml_config
    from rig.identify import IdentifySettings, write_report
    from rig.identify import identify as identify_sessions
    from rig.identify.effects.configured import load_rig
    from rig.recording import read_session
    from rig.recording.reader import ClockChoice

    if clock not in get_args(ClockChoice):
        raise ValueError(f"--clock must be one of {get_args(ClockChoice)}, got {clock!r}")
    refuse_existing_outputs(report, REPORT_OUTPUTS, force)
    config = load_rig(rig) if rig is not None else None
    chosen = load_toml_config(settings, IdentifySettings) if settings else IdentifySettings()
    loaded = []
    for path, name in zip(sessions, session_names(sessions), strict=True):
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such session")
        loaded.append((name, read_session(path, clock=cast(ClockChoice, clock))))
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=console, transient=True) as progress:
        task = progress.add_task("preparing", total=None)
        result = identify_sessions(
            loaded, experiment, config, chosen, tuple(free or ()), tuple(fix or ()),
            _values(set_value or []), point_rate,
            progress=lambda message: progress.update(task, description=message))
    document = write_report(result, report, rig)
    added = ", ".join(e["name"] for e in document["effects_added"]) or "none"
    say(f"effects added: {added}; stopped because {document['stop_reason']}")
    for split in ("fit", "heldout"):
        before, after = document["error_before"][split], document["error_after"][split]
        figures = ", ".join(f"{k} {before[k]:.3g} → {after[k]:.3g}" for k in after
                            if k.endswith(("_rms_rad", "_rms_m")) and k in before)
        say(f"{split}: {figures}")
    free_before = document["error_before"]["heldout"]["free_run"]
    free_after = document["error_after"]["heldout"]["free_run"]
    figures = ", ".join(f"{k} {free_before[k]:.3g} → {free_after[k]:.3g}" for k in free_after
                        if k.endswith(("_rms_rad", "_rms_m")) and k in free_before)
    say(f"free run: {figures} over {free_after['horizon_s']:.3g} s of "
        f"{free_after['span_s']:.3g} s")
    written = document["rig_config"]["path"]
    say(f"wrote {report / 'report.md'} and {report / 'report.json'}"
        + (f"; the identified rig config: {report / written}" if written else ""))
