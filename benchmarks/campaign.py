"""Benchmark: a campaign's overhead per run beyond its recording time, on in-process twins
(configs/campaign-twin.toml's template, 8× real time), rests excluded (a budget that needs
none). Target: under 2 s per run on this machine.

A run's overhead is its wall time (session set-up, recording, shutdown, classification, the
state and the map written) less its recording time ((lead-in + duration) / speed). Where it
goes, from each recording's events on the host clock: `setup` from the run's start to the
lead-in's start (guardian, upload, laser and encoder opened; the twins' process is
the campaign's, started once before the first run), `shutdown` from
output-off to the session's end (relay confirmed off, streams stopped, file closed, guardian
ended) and `after` from there to the run's classification saved.

Run: `python -m benchmarks.campaign` (RIG_BENCH_CAMPAIGN_RUNS sets the number of runs, 6)."""

from __future__ import annotations

import io
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console

REPO = Path(__file__).resolve().parents[1]
DURATION_S = 16.0  # session seconds per run (2 s of host time at 8×)


def campaign_text(template: Path, state_dir: Path, runs: int) -> str:
    frequencies = ", ".join(f"{3.0 + 0.5 * i:g}" for i in range(max(1, runs // 2)))
    return f"""
name = "bench"
session = "{template}"
[grid]
frequencies_hz = [{frequencies}]
voltages_v = [14.0]
subtended_angle_deg = 45.0
[flick]
rad_s = [15.0, 35.0]
[recording]
duration_s = {DURATION_S}
lead_in_s = 1.0
[supply]
kind = "programmable"
[thermal]
max_on_s = 3600.0
rest_s = 1.0
state_dir = "{state_dir}"
"""


def host_s(start_ns: int, session_s: float, speed: float) -> float:
    return start_ns * 1e-9 + session_s / speed


def main() -> None:
    from rig.campaign.runner import CampaignRunner, load_campaign, start_campaign
    from rig.recording import read_session

    runs = int(os.environ.get("RIG_BENCH_CAMPAIGN_RUNS", "6"))
    with tempfile.TemporaryDirectory(prefix="rig-bench-campaign-") as folder_name:
        folder = Path(folder_name)
        config = folder / "campaign.toml"
        template = REPO / "configs" / "session-twin-campaign.toml"
        config.write_text(campaign_text(template, folder / "state", runs))
        out = folder / "out"
        start_campaign(config, out)
        chosen, state = load_campaign(out)
        runner = CampaignRunner(chosen, state, out, console=Console(file=io.StringIO()), live=False)
        started = time.perf_counter()
        outcome = runner.run()
        elapsed = time.perf_counter() - started
        if outcome.done != outcome.total:
            raise SystemExit(
                f"the campaign did not complete: {outcome.stop_reason}; failed {outcome.failed}: "
                + "; ".join(a["outcome"] for r in runner.state.runs for a in r.attempts)
            )
        speed = runner.speed
        recording = (chosen.recording.lead_in_s + chosen.recording.duration_s) / speed
        overheads, setups, shutdowns, afters = [], [], [], []
        for record in runner.state.runs:
            assert record.wall_s is not None and record.started_unix is not None
            data = read_session(out / str(record.session))
            events = {event.kind: event.time for event in data.events}
            session_start = data.start_time_ns * 1e-9
            lead_in_start = host_s(data.start_time_ns, events["output_on"], speed) - (
                chosen.recording.lead_in_s / speed
            )
            off = host_s(data.start_time_ns, events["output_off"], speed)
            end = host_s(data.start_time_ns, events["session_end"], speed)
            overheads.append(record.wall_s - recording)
            setups.append(lead_in_start - record.started_unix)
            shutdowns.append(end - off)
            afters.append(record.started_unix + record.wall_s - end)
            print(
                f"{record.run.run_id}: wall {record.wall_s:.2f} s, overhead "
                f"{overheads[-1]:.2f} s (set-up {setups[-1]:.2f}, of it before the session "
                f"clock {session_start - record.started_unix:.2f}; shutdown "
                f"{shutdowns[-1]:.2f}; after {afters[-1]:.2f})"
            )
    mean = float(np.mean(overheads))
    print(
        f"{len(overheads)} runs of {recording:.2f} s recording (host) at {speed:g}×: campaign "
        f"{elapsed:.1f} s; overhead per run mean {mean:.2f} s, max {max(overheads):.2f} s "
        f"(set-up {np.mean(setups):.2f}, shutdown {np.mean(shutdowns):.2f}, after "
        f"{np.mean(afters):.2f}); target 2 s; load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"overhead_per_run_s={mean:.2f} overhead_max_s={max(overheads):.2f} "
        f"setup_s={np.mean(setups):.2f} shutdown_s={np.mean(shutdowns):.2f} "
        f"after_s={np.mean(afters):.2f} runs={len(overheads)} speed={speed:g} target_s=2.0"
    )


if __name__ == "__main__":
    main()
