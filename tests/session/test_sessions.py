"""End-to-end sessions on the twins, with periodic, stochastic and chaotic switching: what is
recorded equals what the twins sent, rotations are counted right, the output is off
afterwards, and a replay shows the same figures as the live session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.recording import read_attachment, read_session
from rig.session.live_view import SessionStatus
from rig.session.monitor import SessionMonitor
from rig.session.replay import replay_session
from tests.session.session_helpers import (
    WAVEFORMS,
    assert_encoder_matches_truth,
    assert_laser_matches_truth,
    event_kinds,
    flick,
    run_on_twins,
    true_rotations,
    write_session,
)


@pytest.mark.parametrize("kind", sorted(WAVEFORMS))
def test_session_records_what_the_twins_sent(tmp_path: Path, kind: str) -> None:
    _, config = write_session(tmp_path, speed=4.0, waveform=WAVEFORMS[kind], duration_s=8.0)
    run = run_on_twins(config, marks="first note\nsecond note\n", after_output_on=flick)
    result = run.result
    assert result.completed and not result.faults, result.faults
    assert result.output_off_confirmed is True
    generator = run.twins.awg.snapshot()
    assert not generator.active.output_on  # the twin generator's own state: output off

    data = read_session(result.path)
    truth = run.twins.truth()
    assert assert_encoder_matches_truth(data, truth) == result.samples["encoder"]
    # The flick sends the pendulums over the top: the count equals the passes over the top
    # of the true angle at the recorded samples.
    assert result.rotations == true_rotations(data, truth) > 0
    assert assert_laser_matches_truth(data, truth.laser) == result.samples["laser"]
    # The generator played the uploaded points, and the relay signal followed them.
    waveform = config.waveform.build()
    np.testing.assert_array_equal(generator.active_levels, waveform.levels)
    assert generator.active.point_rate_hz == waveform.point_rate
    assert data.switching is not None
    on = next(e.time for e in data.events if e.kind == "output_on")
    off = next(e.time for e in data.events if e.kind == "output_off")
    driven = (data.switching.time > on + 0.5) & (data.switching.time < off)
    assert abs(data.switching.level[driven].mean() - waveform.duty) < 0.1
    assert not data.switching.level[data.switching.time > off + 1.0].any()

    kinds = event_kinds(data)
    for kind_expected in ("instruments", "waveform_uploaded", "output_on", "output_off"):
        assert kind_expected in kinds
    assert [e.detail["text"] for e in data.events if e.kind == "mark"] == [
        "first note",
        "second note",
    ]
    # Output-off follows the planned end within host latency (0.3 s of host time).
    assert config.duration_s <= off - on <= config.duration_s + 0.3 * config.speed
    assert data.metadata["operator"] == "pytest" and data.metadata["time_scale"] == "4"
    # What an identification needs to know of the session: the supply the plant ran at.
    from sim_devices.twin_rig import plant_model

    plant_volts = plant_model(config.twins_config.plant).values["supply.voltage"]
    assert float(data.metadata["supply_voltage_v"]) == plant_volts
    assert data.metadata["effects_simulated"] == "none"
    assert b"kind" in read_attachment(result.path, "session.toml")
    assert data.truth is not None and len(data.truth["t"]) > 0

    # Replay: the same monitor fed from the file ends with the live session's figures.
    replayed = SessionMonitor()
    replay_session(data, replayed, SessionStatus("replay", data.duration), speed=None)
    live, again = run.runner.monitor.snapshot(), replayed.snapshot()
    assert again.angle.samples == live.angle.samples == result.samples["encoder"]
    assert again.laser.samples == live.laser.samples == result.samples["laser"]
    assert again.rotations == live.rotations
    assert again.net_rotations == live.net_rotations
    end = next(e for e in data.events if e.kind == "session_end")
    assert end.detail["rotations"] == live.rotations
    assert end.detail["encoder_samples"] == result.samples["encoder"]
