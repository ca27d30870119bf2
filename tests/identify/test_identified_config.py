"""The identified model becomes the rig's model: `rig identify` writes DIR/rig.toml, and that
config is what the simulator takes to predict a session the fit never saw.

The whole loop, as a user runs it: a free decay (the shaft's friction) and then driven
sessions with a saturating solenoid the fit is not told about, identified in two steps (the
second `--rig` the first's rig.toml), and the driven session held out whole simulated with
`rig simulate --session` from its initial state (at rest, flicked at its start) on the
config before and after. The session's own mains phase and sensor zero come from the
identification (nothing on the rig measures them), the same for both."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rig.cli import app
from rig.config.writing import rig_config_toml
from rig.identify import LIBRARY
from rig.identify.effects.configured import load_rig, rig_model
from rig.identify.measured import displacement_signal
from rig.recording import read_session
from tests.identify.sessions import (
    DRIVEN_START,
    DRIVEN_TRUTH,
    FREE_DECAY_START,
    FREE_DECAY_TRUTH,
    INSTRUMENTS,
    config_with,
    driven_sessions,
    free_decay_initial,
    free_decay_truth,
    measured,
    noise_rms,
    session_model,
)

SATURATION = 0.0045
DURATION = 8.0
VOLTS = (5.0, 7.0, 6.0)  # the last one held out whole
FREE_RUN_FROM_S = 1.0  # the free-run error is taken from here to the end (7 s)


def invoke(*args: str) -> str:
    done = CliRunner().invoke(app, [str(a) for a in args])
    assert done.exit_code == 0, done.output
    return done.output


def free_run_error(simulated: Path, recording, offset: float, rate_hz: float) -> float:
    """RMS of the recording's displacement (block-averaged as the fit sees it) against a
    `rig simulate` run from the session's start, after FREE_RUN_FROM_S."""
    arrays = np.load(simulated / "simulation.npz")
    signal = displacement_signal(recording, rate_hz)
    keep = signal.time >= FREE_RUN_FROM_S
    predicted = np.interp(signal.time[keep], arrays["t"], arrays["y"]) + offset
    return float(np.sqrt(np.mean((signal.value[keep] - predicted) ** 2)))


@pytest.mark.slow
def test_identified_config_predicts_a_held_out_session(tmp_path: Path) -> None:
    # Truth: friction the free decay tells, a solenoid the driven sessions tell, and an
    # effect nobody declares.
    friction = {"c_theta": FREE_DECAY_TRUTH["viscous_theta.c"],
                "sigma_theta": FREE_DECAY_TRUTH["coulomb.sigma_theta"]}
    start = tmp_path / "start.toml"
    start.write_text(rig_config_toml(config_with(friction=FREE_DECAY_START, **DRIVEN_START)))
    truth_config = config_with(friction=friction)
    decay_truth = free_decay_truth(truth_config)
    decay = measured(decay_truth, 20.0, tmp_path / "decay.mcap", seed=5,
                     initial=free_decay_initial(decay_truth), instruments=INSTRUMENTS)
    assert decay.angle is not None
    step1 = tmp_path / "step1"
    invoke("identify", tmp_path / "decay.mcap", "--experiment", "free-decay", "--rig", start,
           "--report", step1)
    first = load_rig(step1 / "rig.toml")
    assert first.identification is not None
    assert set(first.identification.steps[0].changed) == {"friction.c_theta",
                                                          "friction.sigma_theta"}
    assert "solenoid.a" in first.identification.not_informed

    truth = LIBRARY["magnetic_saturation"].apply(
        rig_model(truth_config).with_values(DRIVEN_TRUTH), {"saturation": SATURATION})
    sessions = driven_sessions(truth, VOLTS, DURATION, tmp_path, seed=51)
    settings = tmp_path / "settings.toml"
    settings.write_text('holdout = "last-session"\n')
    step2 = tmp_path / "step2"
    output = invoke("identify", *(tmp_path / f"{name}.mcap" for name, _, _ in sessions),
                    "--experiment", "driven", "--rig", step1 / "rig.toml", "--settings",
                    settings, "--report", step2)
    assert "effects added: magnetic_saturation" in output
    identified = load_rig(step2 / "rig.toml")
    info = identified.identification
    assert info is not None and len(info.steps) == 2
    # Each step's own parameters, each with the step that set it; the rest as they were.
    assert info.fitted["friction.c_theta"].step == 1
    assert info.fitted["solenoid.a"].step == 2
    assert info.fitted["effects.magnetic_saturation.saturation"].step == 2
    assert identified.friction == first.friction
    assert "stop.position" in info.not_informed
    assert identified.stop == load_rig(start).stop
    assert [e.name for e in identified.effects] == ["magnetic_saturation"]
    for value, field, true in ((identified.solenoid.a, "solenoid.a", DRIVEN_TRUTH["solenoid.a"]),
                               (identified.effects[0].parameters["saturation"],
                                "effects.magnetic_saturation.saturation", SATURATION),
                               (identified.friction.c_theta, "friction.c_theta",
                                friction["c_theta"])):
        assert abs(value - true) < 3 * info.fitted[field].stderr, (field, value, true)
    report = tomllib.loads((step2 / "rig.toml").read_text())  # plain TOML, comments aside
    assert report["identification"]["steps"][0]["report"] == "../step1/report.json"

    # The held-out session simulated on the config before and after, from its start.
    held, held_data, wave = sessions[-1]
    phase = info.session_values[f"supply.phase[{held}]"].value
    frequency = info.session_values[f"supply.frequency[{held}]"].value
    offset = info.session_values[f"offset.displacement[{held}]"].value
    recording = tmp_path / f"{held}.mcap"
    common = ("--session", recording, "--flick", "5", "--sample-rate", "2000")
    invoke("simulate", "--config", step2 / "rig.toml", *common, "--out", tmp_path / "after")
    invoke("simulate", "--config", start, *common, "--set", f"supply.phase={phase}",
           "--set", f"supply.frequency={frequency}", "--out", tmp_path / "before")
    rate = 500.0  # the fit's displacement rate (IdentifySettings' default)
    data = read_session(recording)
    after = free_run_error(tmp_path / "after", data, offset, rate)
    before = free_run_error(tmp_path / "before", data, offset, rate)
    noise = noise_rms(session_model(truth, len(VOLTS) - 1, VOLTS[-1]), held_data,
                      "displacement", DURATION, switching=wave, flick=5.0,
                      within=[(FREE_RUN_FROM_S, DURATION)])
    # Within a few times the noise over 7 s, and the drop is what the model's error was.
    assert after < 3 * noise, f"free run after {after:.3g} m vs noise {noise:.3g} m"
    assert before > 5 * noise
    assert before**2 - after**2 >= 0.8 * (before**2 - noise**2)
    print(f"free-run displacement RMS {FREE_RUN_FROM_S:g}-{DURATION:g} s: before "
          f"{before:.3g} m, after {after:.3g} m, noise {noise:.3g} m; phase "
          f"{math.degrees(phase):.1f}°")

