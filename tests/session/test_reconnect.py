"""A USB cable pulled for 2 s during a session, on the twins in real time (the twin's pty
vanishes and comes back at the same stable path, as /dev/serial/by-id does): the session
records its whole duration, each gap is a pair of events, nothing sent outside the gaps is
lost, the output is off while the relay signal cannot be watched (the default policy) and the
summary and exit status say what happened."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np

from rig.recording import read_session
from rig.session.config import load_session_config
from rig.session_data import SessionData
from sim_devices.config import Unplug
from tests.session.session_helpers import (
    TwinRun,
    laser_rows,
    realtime_twins_toml,
    run_on_twins,
    session_seconds,
    session_toml,
)

UNPLUGS = {"encoder": 1.0, "laser": 5.0}  # plant s after output-on
UNPLUG_S = 2.0
IN_FLIGHT_S = 0.5  # values measured before the unplug that may not have been read yet [s]


def _run(tmp_path: Path) -> tuple[TwinRun, dict[str, float]]:
    (tmp_path / "twins.toml").write_text(realtime_twins_toml(11, "rigenc-v1"))
    text = session_toml(tmp_path, duration_s=10.0, extra="reconnect_timeout_s = 10.0")
    (tmp_path / "session.toml").write_text(
        text.replace('protocol = "legacy-a7"', 'protocol = "rigenc-v1"')
    )
    config = load_session_config(tmp_path / "session.toml")
    starts: dict[str, float] = {}

    def inject(twins: Any) -> None:
        now = twins.now()
        for device, delay in UNPLUGS.items():
            fault = Unplug(device=device, at_s=now + delay, duration_s=UNPLUG_S)
            starts[device] = twins.inject(fault).at_s

    return run_on_twins(config, after_output_on=inject), starts


def _detail(data: SessionData, kind: str, instrument: str) -> list[Any]:
    return [e for e in data.events if e.kind == kind and e.detail["instrument"] == instrument]


def test_unplugged_encoder_and_laser_are_reconnected_and_nothing_else_is_lost(
    tmp_path: Path,
) -> None:
    run, starts = _run(tmp_path)
    result = run.result
    assert result.completed and not result.faults, result.faults
    assert len(result.interruptions) == 2, result.interruptions
    assert not run.twins.awg.snapshot().active.output_on
    data = read_session(result.path)
    for name in UNPLUGS:
        assert len(_detail(data, "disconnected", name)) == 1
        (back,) = _detail(data, "reconnected", name)
        assert UNPLUG_S <= back.detail["gap_s"] < UNPLUG_S + 8.0
    # The output was off while the encoder was lost, and on again once it was back.
    kinds = [e.kind for e in data.events]
    lost = kinds.index("disconnected")
    assert "output_off" in kinds[lost:] and "output_resumed" in kinds[lost:]
    end = next(e.time for e in data.events if e.kind == "session_end")
    output_on = next(e.time for e in data.events if e.kind == "output_on")
    assert end - output_on >= 10.0
    _assert_encoder_lost_only_in_its_gap(run, data)
    _assert_laser_lost_only_in_its_gap(run, data, starts["laser"])


def _assert_encoder_lost_only_in_its_gap(run: TwinRun, data: SessionData) -> None:
    """Each boot of the board (it reboots when plugged back in, being USB powered): every
    sample it sent from the first one recorded to the last one recorded is recorded."""
    truth = run.twins.truth()
    assert data.angle is not None and len(truth.encoder_boots) >= 2
    recorded = np.round(data.angle.device_time * 1e6).astype(np.int64)
    restarts = np.flatnonzero(np.diff(recorded) < 0) + 1
    pieces = np.split(np.arange(len(recorded)), restarts)
    assert len(pieces) == 2, f"{len(pieces)} runs of board time recorded"
    bounds = [*truth.encoder_boots, np.inf]
    boots = [
        (truth.encoder["t_sample"] >= start) & (truth.encoder["t_sample"] < stop)
        for start, stop in itertools.pairwise(bounds)
    ]
    for piece in pieces:
        got = recorded[piece]
        # The boot that sent them (the board also reboots when the port is opened).
        sent = next(
            sent
            for sent in (
                np.round(truth.encoder["device_time_s"][boot] * 1e6).astype(np.int64)
                for boot in boots
            )
            if np.isin(got, sent).all()
        )
        window = sent[(sent >= got[0]) & (sent <= got[-1])]
        np.testing.assert_array_equal(got, window)


def _assert_laser_lost_only_in_its_gap(run: TwinRun, data: SessionData, unplug_at: float) -> None:
    """The sensor kept measuring while its converter was unplugged: the values recorded are
    every value it sent but those from the unplug to the first one recorded after it, each
    at its own slot (the slots the gap took were read off the receive times)."""
    truth = run.twins.truth().laser
    stream = data.displacement
    assert stream is not None
    # Every measurement is a slot of the sensor's output (at this rate and baud); while its
    # output was off for the driver's set-up after the reconnection, it sent none.
    sent = np.asarray(truth["sent"], dtype=bool)
    digits = np.asarray(truth["digits"]).astype(np.int64)
    taken = np.asarray(truth["t_sample"])
    slots = np.round((stream.device_time - stream.device_time[0]) * 2500.0).astype(np.int64)
    gap = int(np.flatnonzero(np.diff(slots) > 1000)[0]) + 1  # the gap: 2 s is 5000 slots
    good = stream.flags == 0
    # Placed by the values before the gap; those after must then sit at their own slots.
    rows = laser_rows(data, digits, session_seconds(run, data)(taken), float(stream.time[gap]))
    np.testing.assert_array_equal(digits[rows][good], stream.digits[good])
    assert sent[rows].all()
    span = np.arange(rows[0], rows[-1] + 1)
    missing = np.setdiff1d(span[sent[span]], rows)
    # One run of values is missing, around the gap: from what was still on its way when the
    # cable went (the converter's and the port's buffers go with it; the reader may have been
    # late, on a busy host) to the first value after the stream was restarted.
    assert missing.size and (missing > rows[gap - 1]).all() and (missing < rows[gap]).all()
    assert taken[missing].min() >= unplug_at - IN_FLIGHT_S
