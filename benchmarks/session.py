"""Lab sessions on the twins, which run in a process of their own (`sim_devices.TwinProcess`)
while `rig.session.SessionRunner` records them as on a lab day (guardian, live monitor,
crash-safe writer).

1. Ten times the nominal data rates: the twins run 10× faster than real time, twice: with the
   new encoder firmware (2 kHz becomes 20 kHz) and with the thesis sketch (370 lines/s become
   3.7 kHz); the laser's 2.5 kHz becomes 25 kHz. Reported: samples lost (what was recorded
   against what the twins sent), the runner's CPU while recording (its own process, the twins
   excluded; `cpu_percent` is the new firmware's), and the most bytes that waited at the twins
   for the host to read them while recording (a pty holds about 20 kB, which the new firmware
   fills in 70 ms at 10×; what it cannot take waits, as a real board and the host's USB stack
   keep it). Encoder samples are placed in the truth by their device time, laser values by
   their sample numbers and true times (`rig.session.alignment.laser_rows`).
2. Inter-stream alignment in real time (1×) with the faults the issue names injected: the
   encoder board's resonator 0.4 % fast, the laser's crystal 300 ppm slow, and both behind
   USB-serial chips holding bytes up to their 16 ms latency timer (62-byte packets). Each
   recorded sample's time is compared with the twin's ground truth for it (rig.session.
   alignment); `align_ms` is the largest |encoder error − laser error| with the output on
   (the lead-in warms the online clock fit up), `align_p99_ms` its 99th percentile;
   `align_refit_ms` and `align_refit_p99_ms` the same after the offline refit over the
   whole session (the issue's 0.5 ms target; tests/session/test_alignment.py checks p99s).
3. 1 and 2 again while another process keeps one core busy (`loaded_*`): the recorder, not
   the twins, must cope; the target is still nothing lost and 0.5 ms.
4. Reading a one-hour recording back into arrays (`benchmarks.recording.hour_session`;
   RIG_BENCH_HOUR_S shortens it and the figure is scaled to an hour).

Run: `python -m benchmarks.session`."""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sim_devices.config import TwinsConfig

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


@contextlib.contextmanager
def _busy_core() -> Iterator[None]:
    """Competing load: one process that keeps one core busy for as long as it runs."""
    load = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        load.kill()
        load.wait()


def _cpu_s(pid: int) -> float:
    """CPU time (user + system) a process has used so far [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _twins_config(setup: Setup) -> TwinsConfig:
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
    return config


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


def live_session(folder: Path, setup: Setup) -> dict[str, float]:
    from rig.recording import read_session
    from rig.session.alignment import AlignmentError, laser_rows, twin_alignment
    from rig.session.runner import SessionRunner
    from sim_devices.twin_process import TwinProcess

    folder.mkdir(parents=True)
    with TwinProcess(_twins_config(setup), run_dir=folder / "twins") as twins:
        ports = (twins.encoder_port, twins.laser_port, twins.awg_resource)
        runner = SessionRunner(_session(folder, ports, setup), live=False)
        usage: dict[str, Any] = {}

        def ports() -> tuple[int, int]:  # (most bytes waiting, bytes discarded) at the twins
            devices = ("encoder.port", "laser.port")
            return (
                max(twins.get(f"{device}.most_queued_bytes") for device in devices),
                sum(twins.get(f"{device}.bytes_overflowed") for device in devices),
            )

        def figures() -> tuple[Any, ...]:
            own = resource.getrusage(resource.RUSAGE_SELF)
            return own, time.monotonic(), _cpu_s(twins.pid), *ports()

        def measure() -> None:  # the recording phase only: output-on to the planned end
            while not runner.status.output_on:
                time.sleep(0.005)
            for device in ("encoder", "laser"):
                twins.call(f"{device}.port.reset_most_queued")
            usage["start"] = figures()
            while runner.status.phase not in ("stopping", "completed") and runner.status.output_on:
                time.sleep(0.005)
            usage["end"] = figures()  # the readers stop after it: the twins' queues then fill

        threading.Thread(target=measure, daemon=True).start()
        result = runner.run()
        truth = twins.truth()
        output_on = twins.awg.snapshot().active.output_on
    (start, t0, twins_cpu0, _, overflowed0) = usage["start"]
    (end, t1, twins_cpu1, most_queued, overflowed1) = usage["end"]
    overflowed = overflowed1 - overflowed0
    cpu = (end.ru_utime - start.ru_utime) + (end.ru_stime - start.ru_stime)
    wall = t1 - t0
    data = read_session(result.path)
    assert data.angle is not None and data.displacement is not None
    boot = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    encoder_truth = {name: values[boot] for name, values in truth.encoder.items()}
    sent_us = np.round(encoder_truth["device_time_s"] * 1e6).astype(np.int64)
    recorded_us = np.round(data.angle.device_time * 1e6).astype(np.int64)
    encoder_lost, duplicates = _lost(recorded_us, sent_us)
    session_clock, plant_clock = runner.clock, twins.clock
    assert session_clock is not None

    def session_ns(plant_s: np.ndarray) -> np.ndarray:
        return session_clock.from_monotonic(plant_clock.monotonic_ns_of(plant_s))

    def session_s(plant_s: np.ndarray) -> np.ndarray:
        return (session_ns(plant_s) - data.start_time_ns) * 1e-9

    try:  # values sent between the first and the last recorded one that were not recorded
        rows = laser_rows(data, truth.laser, session_s)
        laser_lost = int(rows[-1] - rows[0] + 1 - len(np.unique(rows)))
        duplicates += len(rows) - len(np.unique(rows))
    except AlignmentError as error:  # lost or changed values: none of them can be trusted
        print(f"  laser: {error}")
        laser_lost = len(data.displacement.digits)
    encoder_hz, laser_hz = (
        len(stream.time) / (stream.time[-1] - stream.time[0]) * setup.speed
        for stream in (data.angle, data.displacement)
    )
    output_on_s = next(event.time for event in data.events if event.kind == "output_on")
    measured: dict[str, tuple[float, float, str]] = {}
    for name, recording in (("online", data), ("refit", None)):
        try:  # a recording the truth cannot be matched with is reported, a failed figure
            if recording is None:
                recording = read_session(result.path, clock="refit")
            alignment = twin_alignment(
                recording, encoder_truth, truth.laser, session_ns, since_s=output_on_s
            )
            measured[name] = (alignment.max_ms, alignment.p99_ms, alignment.summary())
        except AlignmentError as error:
            measured[name] = (float("inf"), float("inf"), f"cannot be measured: {error}")
    flagged = float(np.mean(data.displacement.flags != 0))
    print(
        f"{setup.protocol} session ×{setup.speed:g} for {setup.duration_s:g} s of session time "
        f"({wall:.1f} s of host time recording; encoder clock {setup.encoder_clock_ppm:+g} ppm, "
        f"laser {setup.laser_clock_ppm:+g} ppm, USB latency timer: {setup.usb_latency}): "
        f"encoder {encoder_hz:.0f} samples per host second, laser {laser_hz:.0f}; recorded "
        f"{result.samples}; driver-reported drops {result.dropped}; lost against the twins: "
        f"encoder {encoder_lost}, laser {laser_lost}; duplicates {duplicates}; most bytes "
        f"waiting at the twins for the host while recording {most_queued}; bytes discarded "
        f"by a full queue {overflowed}; laser values flagged {flagged:.2%}; runner CPU "
        f"{100 * cpu / wall:.1f} % of one core while recording (the twins' process "
        f"{100 * (twins_cpu1 - twins_cpu0) / wall:.0f} %); faults {result.faults or 'none'}; "
        f"output off afterwards: {not output_on}"
    )
    scaled = f" (the host's latency counts ×{setup.speed:g} here)" if setup.speed != 1 else ""
    print(f"  recorded times, output on{scaled}: {measured['online'][2]}")
    print(f"  offline refit (`read_session(clock='refit')`): {measured['refit'][2]}")
    return {
        "lost": float(encoder_lost + laser_lost + duplicates + overflowed),
        "faults": float(len(result.faults)),
        "cpu_percent": 100 * cpu / wall,
        "cpu_s_per_session_s": cpu * setup.speed / setup.duration_s,
        "align_ms": measured["online"][0],
        "align_p99_ms": measured["online"][1],
        "align_refit_ms": measured["refit"][0],
        "align_refit_p99_ms": measured["refit"][1],
    }


def _sessions(folder: Path) -> dict[str, dict[str, float]]:
    """The fast sessions (both protocols) and the alignment session, in `folder`."""
    figures = {
        protocol: live_session(folder / protocol, Setup(protocol, FAST_SPEED, FAST_DURATION_S))
        for protocol in PROTOCOLS
    }
    figures["alignment"] = live_session(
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
    return figures


def main() -> None:
    from benchmarks.recording import hour_session

    hour_s = float(os.environ.get("RIG_BENCH_HOUR_S", "3600"))
    with tempfile.TemporaryDirectory(prefix="rig-bench-session-") as name:
        folder = Path(name)
        quiet = _sessions(folder / "quiet")
        print("again, with another process keeping one core busy:")
        with _busy_core():
            loaded = _sessions(folder / "loaded")
        hour = hour_session(folder, hour_s)
    new, legacy, aligned = quiet["rigenc-v1"], quiet["legacy-a7"], quiet["alignment"]
    loaded_lost = sum(loaded[protocol]["lost"] for protocol in PROTOCOLS)
    loaded_faults = sum(figures["faults"] for figures in loaded.values())
    print(
        f"lost_samples={new['lost'] + legacy['lost']:.0f} cpu_percent={new['cpu_percent']:.1f} "
        f"read_hour_s={hour['read_s'] * 3600 / hour_s:.2f} "
        f"read_hour_cpu_s={hour['read_cpu_s'] * 3600 / hour_s:.2f} "
        f"align_ms={aligned['align_ms']:.3f} align_p99_ms={aligned['align_p99_ms']:.3f} "
        f"align_refit_ms={aligned['align_refit_ms']:.3f} "
        f"align_refit_p99_ms={aligned['align_refit_p99_ms']:.3f} "
        f"lost_samples_new_firmware={new['lost']:.0f} lost_samples_legacy={legacy['lost']:.0f} "
        f"cpu_percent_legacy={legacy['cpu_percent']:.1f} "
        f"cpu_s_per_session_s_10x={new['cpu_s_per_session_s']:.3f} "
        f"loaded_lost_samples={loaded_lost:.0f} "
        f"loaded_align_ms={loaded['alignment']['align_ms']:.3f} "
        f"loaded_align_p99_ms={loaded['alignment']['align_p99_ms']:.3f} "
        f"loaded_cpu_percent={loaded['rigenc-v1']['cpu_percent']:.1f} "
        f"loaded_faults={loaded_faults:.0f}"
    )


if __name__ == "__main__":
    main()
