"""Lab sessions on the twins, which run in a process of their own while
`rig.session.SessionRunner` records them as on a lab day (guardian, live monitor, crash-safe
writer).

1. Ten times the nominal data rates: the twins run 10× faster than real time, twice: with the
   new encoder firmware (2 kHz becomes 20 kHz) and with the thesis sketch (370 lines/s become
   3.7 kHz); the laser's 2.5 kHz becomes 25 kHz. Reported: samples lost (what was recorded
   against what the twins sent), the runner's CPU while recording (its own process, the twins
   excluded; `cpu_percent` is the new firmware's), and the most bytes that waited at the twins
   for the host to read them (a pty holds about 20 kB, which the new firmware fills in 70 ms
   at 10×; what it cannot take waits, as a real board and the host's USB stack keep it).
2. Inter-stream alignment in real time (1×) with the faults the issue names injected: the
   encoder board's resonator 0.4 % fast, the laser's crystal 300 ppm slow, and both behind
   USB-serial chips holding bytes up to their 16 ms latency timer (62-byte packets). Each
   recorded sample's time is compared with the twin's ground truth for it (rig.session.
   alignment); `align_ms` is the largest |encoder error − laser error| with the output on
   (the lead-in warms the online clock fit up), `align_p99_ms` its 99th percentile.
3. Reading a one-hour recording back into arrays (`benchmarks.recording.hour_session`;
   RIG_BENCH_HOUR_S shortens it and the figure is scaled to an hour).

Run: `python -m benchmarks.session`."""

from __future__ import annotations

import multiprocessing
import os
import resource
import tempfile
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

FAST_SPEED = 10.0
FAST_DURATION_S = 100.0  # session time recorded with the output on [s]
ALIGN_DURATION_S = 30.0
ENCODER_ZERO_12BIT = 1234
# The new firmware (2 kHz nominal, 20 kHz here) and the thesis sketch (370 lines/s, 3.7 kHz).
PROTOCOLS = ("rigenc-v1", "legacy-a7")
REPO = Path(__file__).resolve().parents[1]
USB_LATENCY = {"kind": "usb_latency", "at_s": 0.0, "latency_timer_s": 0.016, "packet_bytes": 62}


@dataclass(frozen=True)
class Setup:
    protocol: str
    speed: float
    duration_s: float
    encoder_clock_ppm: float = 0.0
    laser_clock_ppm: float = 0.0
    usb_latency: bool = False


def _twins(connection: Connection, config_json: str, run_dir: str) -> None:
    """The simulated rig in its own process: ports out, then the ground truth when asked."""
    from sim_devices.config import TwinsConfig
    from sim_devices.twin_rig import TwinRig

    twins = TwinRig(TwinsConfig.model_validate_json(config_json), run_dir=Path(run_dir))
    twins.start()
    started = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
    connection.send((twins.encoder_port, twins.laser_port, twins.awg_resource))
    queued: list[tuple[float, int]] = []  # how far the host fell behind, seen from the twins
    while not connection.poll(0.002):
        waiting = twins.encoder.port.queued_bytes + twins.laser.port.queued_bytes
        queued.append((time.monotonic(), waiting))
    connection.recv()
    truth = twins.truth()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = usage.ru_utime + usage.ru_stime - started[1].ru_utime - started[1].ru_stime
    connection.send(
        {
            "encoder": truth.encoder,
            "laser": truth.laser,
            "boots": truth.encoder_boots,
            "plant_clock": twins.clock,
            "bytes_overflowed": twins.encoder.port.bytes_overflowed
            + twins.laser.port.bytes_overflowed,
            "queued": np.array(queued),
            "output_on": twins.awg.snapshot().active.output_on,
            "cpu_percent": 100 * cpu / (time.monotonic() - started[0]),
        }
    )
    connection.recv()
    twins.stop()


def _twins_config(setup: Setup) -> str:
    from sim_devices.config import TwinsConfig, load_twins_config

    mounted = load_twins_config(REPO / "configs/twins.toml").laser  # the sensor as set up
    faults = (
        [{**USB_LATENCY, "device": device} for device in ("encoder", "laser")]
        if setup.usb_latency
        else []
    )
    config = TwinsConfig.model_validate(
        {
            "seed": 2,
            "speed": setup.speed,
            "plant": {"flicks": [{"at_s": 20.0, "dtheta_dot_rad_s": 30.0}], "truth_keep_s": 600},
            "encoder": {
                "protocol": setup.protocol,
                "magnet_zero_counts": ENCODER_ZERO_12BIT,
                "clock_error_ppm": setup.encoder_clock_ppm,
            },
            "laser": {
                "measuring_range_mm": mounted.measuring_range_mm,
                "start_of_range_mm": mounted.start_of_range_mm,
                "rest_distance_mm": mounted.rest_distance_mm,
                "boot_s": 0.5,
                "clock_error_ppm": setup.laser_clock_ppm,
            },
            "awg": {"command_table": str(REPO / "configs/instruments/wavetek75.toml")},
            "faults": faults,
        }
    )
    return config.model_dump_json()


def _session(folder: Path, ports: tuple[str, str, str], setup: Setup) -> Any:
    from rig.session.config import load_session_config

    encoder, laser, generator = ports
    path = folder / "session.toml"
    path.write_text(
        f"""
name = "benchmark"
duration_s = {setup.duration_s}
lead_in_s = 2.0
time_scale = {setup.speed}
output = "{folder / "session.mcap"}"
[waveform]
kind = "square"
frequency = 4.0
points_per_period = 6
cycles = 126
[encoder]
port = "{encoder}"
protocol = "{setup.protocol}"
zero_count_12bit = {ENCODER_ZERO_12BIT}.0
[laser]
port = "{laser}"
[generator]
resource = "{generator}"
[thermal]
state_dir = "{folder / "state"}"
"""
    )
    return load_session_config(path)


def _lost(recorded: np.ndarray, sent: np.ndarray) -> tuple[int, int]:
    """(sent samples within the recorded span that were not recorded, recorded duplicates)."""
    window = sent[(sent >= recorded[0]) & (sent <= recorded[-1])]
    return len(np.setdiff1d(window, recorded)), len(recorded) - len(np.unique(recorded))


def _laser_lost(recorded: np.ndarray, truth: dict[str, np.ndarray]) -> int:
    """Values the twin sensor sent between the first and the last recorded ones that were not
    recorded (or recorded values too many): both ends are placed in what was sent by their
    first and last 64 values."""
    sent = truth["digits"][truth["sent"].astype(bool)].astype(np.int64)
    windows = np.lib.stride_tricks.sliding_window_view(sent, 64)
    heads = np.flatnonzero((windows == recorded[:64]).all(axis=1))
    tails = np.flatnonzero((windows == recorded[-64:]).all(axis=1))
    if len(heads) != 1 or len(tails) != 1:
        raise RuntimeError("the recorded laser values cannot be placed in what the twin sent")
    spanned = int(tails[0]) + 64 - int(heads[0])
    return abs(spanned - len(recorded))


def live_session(folder: Path, setup: Setup) -> dict[str, float]:
    from rig.recording import read_session
    from rig.session.alignment import twin_alignment
    from rig.session.runner import SessionRunner

    context = multiprocessing.get_context("spawn")
    ours, theirs = context.Pipe()
    folder.mkdir()
    twins = context.Process(
        target=_twins, args=(theirs, _twins_config(setup), str(folder / "twins"))
    )
    twins.start()
    try:
        ports = ours.recv()
        runner = SessionRunner(_session(folder, ports, setup), live=False)
        usage: dict[str, Any] = {}

        def measure() -> None:  # the recording phase only: output-on to the planned end
            while not runner.status.output_on:
                time.sleep(0.005)
            usage["start"] = (resource.getrusage(resource.RUSAGE_SELF), time.monotonic())
            while runner.status.phase not in ("stopping", "completed") and runner.status.output_on:
                time.sleep(0.005)
            usage["end"] = (resource.getrusage(resource.RUSAGE_SELF), time.monotonic())

        threading.Thread(target=measure, daemon=True).start()
        result = runner.run()
        ours.send("truth")
        truth = ours.recv()
        ours.send("stop")
        twins.join(30)
    finally:
        if twins.is_alive():  # the session failed before the twins were asked to stop
            twins.terminate()
            twins.join(10)
    (start, t0), (end, t1) = usage["start"], usage["end"]
    cpu = (end.ru_utime - start.ru_utime) + (end.ru_stime - start.ru_stime)
    wall = t1 - t0
    at, waiting = truth["queued"].T
    recording = (at >= t0) & (at <= t1)
    most_queued = int(waiting[recording].max()) if recording.any() else 0
    data = read_session(result.path)
    assert data.angle is not None and data.displacement is not None
    boot = truth["encoder"]["t_sample"] >= truth["boots"][-1]
    encoder_truth = {name: values[boot] for name, values in truth["encoder"].items()}
    sent_us = np.round(encoder_truth["device_time_s"] * 1e6).astype(np.int64)
    recorded_us = np.round(data.angle.device_time * 1e6).astype(np.int64)
    encoder_lost, duplicates = _lost(recorded_us, sent_us)
    laser_lost = _laser_lost(data.displacement.digits.astype(np.int64), truth["laser"])
    encoder_hz, laser_hz = (
        len(stream.time) / (stream.time[-1] - stream.time[0]) * setup.speed
        for stream in (data.angle, data.displacement)
    )
    session_clock, plant_clock = runner.clock, truth["plant_clock"]
    assert session_clock is not None
    output_on = next(event.time for event in data.events if event.kind == "output_on")
    alignment = twin_alignment(
        data,
        encoder_truth,
        truth["laser"],
        lambda plant_s: session_clock.from_monotonic(plant_clock.monotonic_ns_of(plant_s)),
        since_s=output_on,
    )
    flagged = float(np.mean(data.displacement.flags != 0))
    print(
        f"{setup.protocol} session ×{setup.speed:g} for {setup.duration_s:g} s of session time "
        f"({wall:.1f} s of host time recording; encoder clock {setup.encoder_clock_ppm:+g} ppm, "
        f"laser {setup.laser_clock_ppm:+g} ppm, USB latency timer: {setup.usb_latency}): "
        f"encoder {encoder_hz:.0f} samples per host second, laser {laser_hz:.0f}; recorded "
        f"{result.samples}; driver-reported drops {result.dropped}; lost against the twins: "
        f"encoder {encoder_lost}, laser {laser_lost}; duplicates {duplicates}; most bytes "
        f"waiting at the twins for the host {int(waiting.max())} (while recording "
        f"{most_queued}); bytes discarded by a full queue {truth['bytes_overflowed']}; "
        f"laser values flagged {flagged:.2%}; runner CPU {100 * cpu / wall:.1f} % of one core "
        f"while recording (the twins' process {truth['cpu_percent']:.0f} %); faults "
        f"{result.faults or 'none'}; output off afterwards: {not truth['output_on']}"
    )
    scaled = f" (the host's latency counts ×{setup.speed:g} here)" if setup.speed != 1 else ""
    print(f"  recorded times, output on{scaled}: {alignment.summary()}")
    return {
        "lost": float(encoder_lost + laser_lost + duplicates + truth["bytes_overflowed"]),
        "cpu_percent": 100 * cpu / wall,
        "cpu_s_per_session_s": cpu * setup.speed / setup.duration_s,
        "align_ms": alignment.max_ms,
        "align_p99_ms": alignment.p99_ms,
    }


def main() -> None:
    from benchmarks.recording import hour_session

    hour_s = float(os.environ.get("RIG_BENCH_HOUR_S", "3600"))
    with tempfile.TemporaryDirectory(prefix="rig-bench-session-") as name:
        folder = Path(name)
        fast = {
            protocol: live_session(folder / protocol, Setup(protocol, FAST_SPEED, FAST_DURATION_S))
            for protocol in PROTOCOLS
        }
        aligned = live_session(
            folder / "alignment",
            Setup(
                "rigenc-v1",
                1.0,
                ALIGN_DURATION_S,
                encoder_clock_ppm=4000.0,
                laser_clock_ppm=-300.0,
                usb_latency=True,
            ),
        )
        hour = hour_session(folder, hour_s)
    new, legacy = fast["rigenc-v1"], fast["legacy-a7"]
    print(
        f"lost_samples={new['lost'] + legacy['lost']:.0f} cpu_percent={new['cpu_percent']:.1f} "
        f"read_hour_s={hour['read_s'] * 3600 / hour_s:.2f} "
        f"read_hour_cpu_s={hour['read_cpu_s'] * 3600 / hour_s:.2f} "
        f"align_ms={aligned['align_ms']:.3f} align_p99_ms={aligned['align_p99_ms']:.3f} "
        f"lost_samples_new_firmware={new['lost']:.0f} lost_samples_legacy={legacy['lost']:.0f} "
        f"cpu_percent_legacy={legacy['cpu_percent']:.1f} "
        f"cpu_s_per_session_s_10x={new['cpu_s_per_session_s']:.3f}"
    )


if __name__ == "__main__":
    main()
