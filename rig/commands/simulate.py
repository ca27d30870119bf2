"""`rig simulate`: run the model on a switching waveform and write its time histories."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from rig.commands._common import Force, console, refuse_existing_outputs, say

if TYPE_CHECKING:
    from rig.config.rig import RigConfig
    from rig.identify.session_prediction import SessionPrediction
    from rig.session_data import SessionData
    from rig.waveforms import SwitchingWaveform

SIMULATION_OUTPUTS = ("simulation.npz", "session.mcap", "simulation.png", "summary.json")


def simulate_command(
    config: Annotated[Path, typer.Option(
        help="rig config TOML, e.g. configs/rig-45deg.toml or the DIR/rig.toml `rig identify` "
        "wrote (its effects included)")],
    waveform: Annotated[
        str,
        typer.Option(
            help="switching waveform: square:4, square:4,duty=0.3, stochastic:seed=3, chaotic, "
            "thesis@24, file:points.txt@500 (see `rig waveform --help`)"
        ),
    ] = "square:4",
    duration: Annotated[float, typer.Option(min=0.01, help="simulated time [s]")] = 60.0,
    flick: Annotated[float, typer.Option(help="θ̇ given by a flick at t = 0 [rad/s]")] = 40.0,
    voltage: Annotated[
        float | None, typer.Option(help="supply amplitude [V]; default: the config's")
    ] = None,
    sample_rate: Annotated[float, typer.Option(min=1.0, help="output samples per second")] = 1000,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("simulation"),
    effect: Annotated[list[str] | None, typer.Option(
        help="add an effect of the identification library to the simulated rig, "
        "NAME[:param=value,...] (repeatable), e.g. magnetic_saturation:saturation=0.0045; "
        "names: `rig/identify/README.md`. For making data with an effect the fit is not "
        "told about")] = None,
    measured: Annotated[Literal["legacy", "rigenc"] | None, typer.Option(
        help="write session.mcap as the instruments would have recorded it, not exact: "
        "`legacy` (thesis sketch: 370 lines/s, 10-bit, 0.1 ms timing scatter) or `rigenc` "
        "(rigenc-v1 firmware: 1 kHz, 10-bit, µs stamps); laser noise 1.5 µm at 2.5 kHz")]
        = None,
    seed: Annotated[int, typer.Option(help="seed of the measurement noise (--measured)")] = 0,
    session: Annotated[Path | None, typer.Option(
        help="predict this recorded session instead: its waveform in the phase it played and "
        "its supply voltage, from the state measured in it; --waveform, --duration and "
        "--flick are then the recording's")] = None,
    after_on: Annotated[float, typer.Option(
        min=0, help="with --session: start the prediction this long after output-on [s] "
        "(after a flick, to predict from the state it left)")] = 0.0,
    force: Force = False,
) -> None:
    """Simulate the rig and write, into OUT: simulation.npz (arrays t, y [m], ydot [m/s],
    theta [rad], thetadot [rad/s], current [A], relay [0/1], edge_times [s], edge_levels,
    impact_times [s]), session.mcap (the same as a rig recording, for `rig analyze`),
    simulation.png (angle, displacement, current, switching) and summary.json (--force to
    replace those of an earlier run in OUT)."""
    import numpy as np

    from rig.identify.effects.configured import load_rig, rig_model
    from rig.model import simulate
    from rig.model.plots import plot_time_histories
    from rig.recording import write_session
    from rig.session_data import from_simulation
    from rig.waveforms import parse_waveform_spec

    refuse_existing_outputs(out, SIMULATION_OUTPUTS, force)
    rig_config = load_rig(config)
    prediction = recorded = None
    if session is not None:
        recorded, played, prediction = _session_plan(session, after_on)
        switching = prediction.switching  # the waveform from the point it was at the start
        duration, flick = prediction.duration_s, 0.0
        waveform = f"{played.label} (from {session.name})"
        if voltage is None and "supply_voltage_v" in recorded.metadata:
            voltage = float(recorded.metadata["supply_voltage_v"])
    model = rig_model(rig_config, voltage, effects=effect or ())
    if prediction is None:
        switching = parse_waveform_spec(waveform).build()
    elif session is not None and (own := _identified_supply(rig_config, session)):
        # The session's own mains as the identification found it (phase at its t = 0).
        model = model.with_values({"supply.frequency": own["supply.frequency"]})
        phase = own["supply.phase"] + 2 * math.pi * own["supply.frequency"] * prediction.start_s
        model = model.with_values({"supply.phase": math.remainder(phase, 2 * math.pi)})
    else:
        model = prediction.model(model)
        if prediction.mains_phase_at_on_rad is None:
            say("the recording does not say the mains phase at output-on (nothing on the rig "
                "measures it): the prediction takes the config's, and a flick's fate can turn "
                "on it", "yellow", "note")
    initial = None if prediction is None else prediction.initial
    with console.status(f"simulating {duration:g} s of {model.name}…"):
        result = simulate(model, switching, duration, sample_rate=sample_rate, flick=flick,
                          initial=initial)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "simulation.npz", **result.as_arrays())
    if measured is None:
        data = from_simulation(result)
    else:
        from rig.identify import record
        from rig.identify.measurement import INSTRUMENT_PRESETS

        data = record(model, switching, duration, INSTRUMENT_PRESETS[measured],
                      initial=initial, flick=flick, seed=seed)
    start_s = 0.0
    if prediction is not None and recorded is not None:  # on the recording's clock
        start_s = prediction.start_s
        data.start_time_ns = recorded.start_time_ns + round(start_s * 1e9)
    write_session(
        out / "session.mcap",
        data,
        {
            "rig_config": config.read_text(),
            "waveform": waveform,
            "waveform_point_rate_hz": repr(switching.point_rate),
            "flick_rad_s": str(flick),
            "supply_voltage_v": repr(model.values["supply.voltage"]),
            "effects_simulated": ", ".join(effect or []) or "none",
            "measured_as": measured or "exact",
            **({} if session is None else {"predicts": str(session),
                                           "prediction_start_s": repr(start_s)}),
        },
        replace=True,  # an earlier run's, refused above without --force
    )
    plot_time_histories(
        result,
        out / "simulation.png",
        title=f"{model.name}, {waveform}, {model.values['supply.voltage']:g} V",
        time_offset=start_s,
    )
    turns = float((result.theta[-1] - result.theta[0]) / (2 * np.pi))
    summary = {
        "config": str(config),
        "waveform": waveform,
        "duration_s": duration,
        "flick_rad_s": flick,
        "supply_voltage_v": model.values["supply.voltage"],
        "support_peak_to_peak_mm": float(np.ptp(result.y) * 1e3),
        "net_turns": turns,
        "impacts": len(result.impact_times),
        "peak_current_a": float(np.max(np.abs(result.current))),
        "solver": result.stats,
    }
    if prediction is not None:
        summary |= {
            "session": str(session),
            "start_s": prediction.start_s,
            "initial_state": dict(zip(("y_m", "ydot_m_s", "theta_rad", "thetadot_rad_s",
                                       "current_a"), prediction.initial.tolist(), strict=True)),
            "measured_net_turns": prediction.measured_turns,
        }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    console.print_json(json.dumps(summary))
    if prediction is not None:
        say(f"from {prediction.start_s:.2f} s to {prediction.start_s + duration:.2f} s of "
            f"{session}: the model predicts {turns:+.1f} net turns, the encoder measured "
            f"{prediction.measured_turns:+.1f}")
    say(f"wrote {out}/simulation.npz, session.mcap, simulation.png, summary.json")


def _identified_supply(config: RigConfig, session: Path) -> dict[str, float]:
    """The mains phase (at the session's t = 0) and frequency the identification that wrote
    `config` fitted for this session (named by its file's stem), if it did."""
    identified = config.identification
    if identified is None:
        return {}
    names = ("supply.phase", "supply.frequency")
    entries = [identified.session_values.get(f"{name}[{session.stem}]") for name in names]
    if any(entry is None for entry in entries):
        return {}
    return {name: entry.value for name, entry in zip(names, entries, strict=True) if entry}


def _session_plan(
    path: Path, after_on_s: float
) -> tuple[SessionData, SwitchingWaveform, SessionPrediction]:
    """The recording, its waveform (attached as a point file) and where to predict it from."""
    from rig.identify.session_prediction import predict_session
    from rig.recording import read_attachment, read_session
    from rig.waveforms import parse_points

    recorded = read_session(path)
    rate = recorded.metadata.get("waveform_point_rate_hz")
    try:
        points = read_attachment(path, "waveform.txt").decode()
    except KeyError:
        points = None
    if points is None or rate is None:
        raise ValueError(f"{path}: the recording keeps no waveform (waveform.txt and its "
                         "point rate), so it cannot be predicted")
    switching = parse_points(points, float(rate), source=f"{path}: waveform.txt",
                             label=recorded.metadata.get("waveform", ""))
    return recorded, switching, predict_session(recorded, switching, after_on_s)


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate_command)
