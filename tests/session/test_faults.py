"""Instrument faults during a session, injected by the twins: a lost or stuck instrument stops
the session with a clear message, the data up to the fault is kept (exactly what the twins
sent) and the output ends off; faults the data can carry (sensor errors, line noise, a
generator that stops listening for a while) do not stop it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rig.recording import read_session
from rig.session.runner import SessionRunner
from sim_devices.config import Drop, Garbage, SensorError, Silent, Unplug
from tests.session.session_helpers import (
    assert_encoder_matches_truth,
    assert_laser_matches_truth,
    event_kinds,
    keep_twins,
    run_on_twins,
    write_session,
)

SPEED = 4.0


def fault_in(delay_plant_s: float, fault: Any) -> Any:
    """Inject `fault` `delay_plant_s` after the output went on."""

    def inject(twins: Any) -> None:
        twins.inject(fault.model_copy(update={"at_s": twins.now() + delay_plant_s}))

    return inject


# A vanished port is reopened when it comes back (test_reconnect.py); one that stays away
# longer than this is a lost instrument.
NOT_BACK = "reconnect_timeout_s = 1.0"


def test_lost_encoder_stops_the_session_with_the_data_kept(tmp_path: Path) -> None:
    _, config = write_session(tmp_path, speed=SPEED, duration_s=30.0, extra=NOT_BACK)
    run = run_on_twins(config, after_output_on=fault_in(2.0, Unplug(device="encoder", at_s=0)))
    result = run.result
    assert not result.completed
    assert any(f.startswith("encoder") and "not back within 1 s" in f for f in result.faults)
    assert not run.twins.awg.snapshot().active.output_on
    assert result.output_off_confirmed is None  # no relay signal left to watch: said so
    data = read_session(result.path)
    assert assert_encoder_matches_truth(data, run.twins.truth()) == result.samples["encoder"] > 0
    assert "fault" in event_kinds(data) and "disconnected" in event_kinds(data)


def test_stuck_encoder_is_reported_and_stops_the_session(tmp_path: Path) -> None:
    _, config = write_session(tmp_path, speed=SPEED, duration_s=30.0)
    # Half the bytes lost: the port stays and bytes still come, but no line survives whole.
    stuck = Drop(device="encoder", at_s=0, probability=0.5)
    run = run_on_twins(config, after_output_on=fault_in(2.0, stuck))
    assert not run.result.completed
    assert any("encoder" in f and ("no bytes" in f or "no samples" in f) for f in run.result.faults)
    assert not run.twins.awg.snapshot().active.output_on
    data = read_session(run.result.path)
    assert_encoder_matches_truth(data, run.twins.truth())


def test_lost_laser_stops_the_session_with_the_data_kept(tmp_path: Path) -> None:
    _, config = write_session(tmp_path, speed=SPEED, duration_s=30.0, extra=NOT_BACK)
    run = run_on_twins(config, after_output_on=fault_in(2.0, Unplug(device="laser", at_s=0)))
    result = run.result
    assert not result.completed
    assert any("ILD1700" in f or "laser" in f for f in result.faults), result.faults
    assert result.output_off_confirmed is True
    assert not run.twins.awg.snapshot().active.output_on
    data = read_session(result.path)
    assert assert_laser_matches_truth(data, run.twins.truth().laser) == result.samples["laser"]
    assert_encoder_matches_truth(data, run.twins.truth())


def test_pulled_generator_cable_stops_the_session_and_output_goes_off(tmp_path: Path) -> None:
    """The generator keeps playing while its cable is out; once it is back (3 plant s at 4×,
    under a second), the runner's or the guardian's retries switch it off."""
    _, config = write_session(tmp_path, speed=SPEED, duration_s=30.0)
    unplug = Unplug(device="awg", at_s=0, duration_s=3.0)
    run = run_on_twins(config, after_output_on=fault_in(2.0, unplug))
    result = run.result
    assert not result.completed
    assert any(f.startswith("generator") for f in result.faults), result.faults
    assert result.output_off_confirmed is True
    assert not run.twins.awg.snapshot().active.output_on


def test_faults_the_data_can_carry_do_not_stop_the_session(tmp_path: Path) -> None:
    """Laser error codes are kept as flagged samples; garbage on the encoder line costs
    samples (counted) but no bad one is recorded; a generator that stops listening as the
    session ends is switched off once it listens again."""
    _, config = write_session(tmp_path, speed=SPEED, duration_s=12.0)
    faults = [
        (2.0, SensorError(device="laser", at_s=0, duration_s=1.0, code=16372)),
        (2.0, Garbage(device="encoder", at_s=0, duration_s=2.0, events_per_s=50.0)),
        (11.0, Silent(device="awg", at_s=0, duration_s=8.0)),
    ]

    def inject(twins: Any) -> None:
        for delay, fault in faults:
            fault_in(delay, fault)(twins)

    run = run_on_twins(config, after_output_on=inject)
    result = run.result
    assert result.completed and not result.faults, result.faults
    assert result.output_off_confirmed is True
    assert not run.twins.awg.snapshot().active.output_on
    data = read_session(result.path)
    assert data.displacement is not None
    flagged = data.displacement.flags == 16372
    assert flagged.sum() > 0 and np.isnan(data.displacement.displacement[flagged]).all()
    assert np.isfinite(data.displacement.displacement[data.displacement.flags == 0]).all()
    assert_laser_matches_truth(data, run.twins.truth().laser)
    assert result.dropped["encoder"] > 0
    # Lines hit by garbage are dropped, never recorded wrong.
    truth = run.twins.truth()
    recorded = np.round(data.angle.device_time * 1000).astype(np.int64)
    boot = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    sent = np.round(truth.encoder["device_time_s"][boot] * 1000).astype(np.int64)
    position = np.searchsorted(sent, recorded)
    assert (sent[position] == recorded).all()
    np.testing.assert_array_equal(truth.encoder["counts"][boot][position], data.angle.counts)
    # The first output-off went unheard (the generator was silent): the relay kept switching,
    # so the runner sent it again, until the relay signal stayed off.
    first_off = next(event.time for event in data.events if event.kind == "output_off")
    assert "output_off_retry" in event_kinds(data)
    after_first_off = data.switching.time > first_off + 0.5
    assert np.unique(data.switching.level[after_first_off]).size == 2


def test_an_exception_in_the_runner_still_switches_off_and_keeps_the_data(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug in the main loop (raised here on purpose once the output is on) takes the same
    way out: output off, the recording finished and readable, the guardian ended."""
    _, config = write_session(tmp_path, speed=SPEED, duration_s=30.0)
    calls = {"n": 0}
    original = SessionRunner._check_relay_follows

    def failing(self: SessionRunner, clock: Any) -> None:
        calls["n"] += 1
        if calls["n"] > 20:
            raise RuntimeError("a bug in the runner")
        original(self, clock)

    monkeypatch.setattr(SessionRunner, "_check_relay_follows", failing)
    holder: dict[str, Any] = {}
    runner = SessionRunner(config, live=False, on_twins=keep_twins(holder))
    with pytest.raises(RuntimeError, match="a bug in the runner"):
        runner.run()
    twins = holder["twins"]
    assert not twins.awg.snapshot().active.output_on
    data = read_session(tmp_path / "session.mcap")
    assert "output_off" in event_kinds(data)
    assert_encoder_matches_truth(data, twins.truth())
    log = (tmp_path / "state" / "guardian.log").read_text()
    assert "session ended" in log  # the guardian was told, switched off again and exited
