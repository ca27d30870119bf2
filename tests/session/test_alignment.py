"""The streams of a real session share one clock, measured against the twins' ground truth
with the faults the issue names: the encoder board's resonator 0.4 % fast, the laser's crystal
300 ppm slow, and both behind USB-serial chips that hold bytes until a 62-byte packet is full
or their 16 ms latency timer runs out.

What this end-to-end test bounds, and what it leaves to others. It runs the real stack in
real time on a shared host, whose scheduling alone holds a reader late for up to seconds
(under load the laser's reads came 50-120 ms late for whole seconds), so it checks only what
holds with margin there: the faults were real (the raw receive times > 2 ms off), and both
the online fit and the offline refit take them out for all but the worst 1 % of samples
(p99 under 1 ms and under the 0.5 ms target; each stream's median under the target). The
figures themselves, the largest errors included, are measured by `python -m
benchmarks.session` (`align_ms`, `align_refit_ms`), and the fits' precision against the
target is tested deterministically in tests/sync/ (modelled links, wake-up jitter, stalls)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.recording import read_session
from rig.session.alignment import Alignment, AlignmentError, twin_alignment
from rig.session.config import load_session_config
from rig.session_data import AngleStream, DisplacementStream, SessionData
from tests.session.session_helpers import (
    COMMAND_TABLE,
    ENCODER_ZERO_12BIT,
    WAVEFORMS,
    run_on_twins,
    session_toml,
)

TARGET_MS = 0.5
ONLINE_BOUND_MS = 2 * TARGET_MS
ATTEMPTS = 2
SPEED = 1.0  # real time: faster twins would multiply the host's jitter on the session clock
ENCODER_PPM, LASER_PPM = 4000.0, -300.0


def _usb_latency(device: str) -> str:
    return f"""
[[faults]]
kind = "usb_latency"
device = "{device}"
at_s = 0.0
latency_timer_s = 0.016
packet_bytes = 62
"""


def _aligned_session(tmp_path: Path) -> tuple[Alignment, Alignment, Alignment]:
    """One 10 s session on the twins: its alignment online, after the offline refit, and
    with the raw receive times."""
    tmp_path.mkdir(parents=True)
    (tmp_path / "twins.toml").write_text(
        f"""
seed = 5
speed = {SPEED}
[encoder]
protocol = "rigenc-v1"
magnet_zero_counts = {ENCODER_ZERO_12BIT}
clock_error_ppm = {ENCODER_PPM}
[laser]
rest_distance_mm = 40.3
boot_s = 0.3
clock_error_ppm = {LASER_PPM}
[awg]
command_table = "{COMMAND_TABLE}"
{_usb_latency("encoder")}{_usb_latency("laser")}
"""
    )
    session = session_toml(tmp_path, waveform=WAVEFORMS["periodic"], duration_s=10.0)
    # The online fit settles within about 5 s of the start on a loaded host (the session's
    # start-up keeps the readers late for seconds); the offline refit needs no lead-in.
    (tmp_path / "session.toml").write_text(session.replace("lead_in_s = 0.5", "lead_in_s = 5.0"))
    run = run_on_twins(load_session_config(tmp_path / "session.toml"))
    assert run.result.completed and not run.result.faults, run.result.faults
    truth = run.twins.truth()
    this_boot = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    encoder_truth = {name: values[this_boot] for name, values in truth.encoder.items()}
    session_clock, plant_clock = run.runner.clock, run.twins.clock
    assert session_clock is not None

    def session_ns(plant_s: np.ndarray) -> np.ndarray:
        return session_clock.from_monotonic(plant_clock.monotonic_ns_of(plant_s))

    data = read_session(run.result.path)
    output_on = next(event.time for event in data.events if event.kind == "output_on")
    # With the output on (the lead-in warms the online fit up): the recorded times.
    alignment = twin_alignment(data, encoder_truth, truth.laser, session_ns, since_s=output_on)
    assert alignment.compared > 20_000
    refit = twin_alignment(
        read_session(run.result.path, clock="refit"),
        encoder_truth,
        truth.laser,
        session_ns,
        since_s=output_on,
    )
    raw = twin_alignment(
        _with_receive_times(run.result.path), encoder_truth, truth.laser, session_ns, output_on
    )
    return alignment, refit, raw


def _failures(alignment: Alignment, refit: Alignment) -> list[str]:
    """What misses its bound: the recorded times with the output on, each stream's own
    median, and the offline refit (the issue's target), each on its 99th percentile."""
    failures = []
    if alignment.p99_ms >= ONLINE_BOUND_MS:
        failures.append(f"online: {alignment.summary()}")
    # Each stream on its own is placed well too: the known delays from a sample to its last
    # byte (0.29 ms for the encoder's frames, 0.57 ms for the laser's values) are taken out
    # (left in, the laser's alone would break this bound). What remains is the host's own
    # latency in reading the port, which no clock fit can see and which cancels between the
    # streams: 0.1-0.3 ms on a shared 2-core VM (a 1 ms select() overshoots by 0.12 ms there).
    if any(abs(stream.median_ms) >= TARGET_MS for stream in (alignment.encoder, alignment.laser)):
        failures.append(f"a stream's median: {alignment.summary()}")
    # The offline refit over the whole session (`rig info`, `read_session(clock="refit")`)
    # takes the same delays out and meets the target too.
    if refit.p99_ms >= TARGET_MS:
        failures.append(f"refit: {refit.summary()}")
    return failures


def test_the_streams_share_one_clock_the_refit_to_half_a_millisecond(tmp_path: Path) -> None:
    """The host shares its 2 cores with other machines' load, which can hold the twins and
    the readers late for seconds: that is the host, not the clock fit. A second session is
    run when the first misses, and one must meet every bound (both are reported). A laser
    stream the refit cannot number against the truth (a host that held its reader off
    for seconds looks like lost samples) counts as a miss of that session."""
    reports = []
    for attempt in range(ATTEMPTS):
        try:
            alignment, refit, raw = _aligned_session(tmp_path / f"attempt-{attempt}")
        except AlignmentError as error:
            reports.append(f"attempt {attempt + 1}: {error}")
            continue
        # The faults were real: the raw receive times alone are off by milliseconds.
        assert raw.encoder.p99_abs_ms > 2 * ONLINE_BOUND_MS
        assert raw.laser.p99_abs_ms > 2 * ONLINE_BOUND_MS
        failures = _failures(alignment, refit)
        if not failures:
            return
        reports.append(f"attempt {attempt + 1}: " + "; ".join(failures))
    pytest.fail(" | ".join(reports))


def _with_receive_times(path: Path) -> SessionData:
    """The recording with each sample at its (back-dated) receive time instead of its
    synchronized time."""
    from rig.recording.reader import load_recording, to_session_data

    raw = load_recording(path)
    for name in ("encoder", "laser"):
        raw.streams[name]["sync_time_ns"] = raw.streams[name]["receive_time_ns"]
    return to_session_data(raw)


def test_a_recording_that_is_not_of_these_twins_is_refused() -> None:
    time = np.arange(200) * 4e-4
    data = SessionData(
        angle=AngleStream(time, time, np.zeros(200, np.int64), np.zeros(200)),
        displacement=DisplacementStream(
            time, time, np.arange(200), np.zeros(200), np.zeros(200, np.int64)
        ),
    )
    truth_encoder = {"device_time_s": time + 5.0, "t_sample": time}  # other device times
    truth_laser = {"digits": np.arange(200), "sent": np.ones(200, bool), "t_sample": time}
    with pytest.raises(AlignmentError, match="encoder samples"):
        twin_alignment(data, truth_encoder, truth_laser, lambda t: np.round(t * 1e9))
