"""A campaign on the twins (one process of them for the campaign), end to end: every
run recorded and classified, the thermal budget's rest kept between runs, the flick given
through the twins' plant at output-on, the supply twin set per voltage (the recording's supply
voltage, and the plant really driven at it), and a map that reads back as `rig sweep`'s
does."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
from rich.console import Console

from rig.analysis.sweep import CSV_COLUMNS, read_map_csv
from rig.campaign.plan import Run
from rig.campaign.runner import CampaignRunner, load_campaign, start_campaign
from rig.recording import read_session
from rig.session.runner import SessionRunner
from rig.session_data import SessionData
from tests.campaign.campaign_helpers import write_twin_campaign

SPEED = 5.0


def host_time_s(data: SessionData, kind: str) -> float:
    """When an event happened on the host clock [unix s] (session time runs SPEED× faster)."""
    event = next(e for e in data.events if e.kind == kind)
    return data.start_time_ns * 1e-9 + event.time / SPEED


def test_campaign_on_twins_completes_with_the_budgets_rest(tmp_path: Path) -> None:
    # 2 runs of 8 s at 5× are 1.6 s of output-on each (+1 s margin): a 4 s budget allows one
    # run, then the solenoid must rest.
    config_path = write_twin_campaign(
        tmp_path,
        SPEED,
        frequencies="4.0",
        voltages="14.0, 18.0",
        flicks="35.0",
        max_on_s=4.0,
        rest_s=6.0,  # longer than a loaded host takes between two runs anyway
    )
    folder = tmp_path / "out"
    start_campaign(config_path, folder)
    config, state = load_campaign(folder)
    output = io.StringIO()
    truths, handles = [], []

    def before_session(_session: SessionRunner, run: Run) -> None:
        twins = runner.twins
        assert twins is not None
        twins.keep_at_close("plant.truth")
        handles.append(twins)
        if run.run_id != state.runs[0].run.run_id:
            truths.append(twins.plant.truth())

    runner = CampaignRunner(
        config, state, folder, console=Console(file=output), live=False, on_session=before_session
    )
    outcome = runner.run()
    assert runner.twins is None
    truths.append(handles[-1].plant.truth())  # kept at their close
    assert outcome.stop_reason == "completed", output.getvalue()
    assert (outcome.done, outcome.total, outcome.failed) == (2, 2, [])

    saved = json.loads((folder / "campaign.json").read_text())
    assert [r["status"] for r in saved["runs"]] == ["done", "done"]
    # The budget's rest was kept: the output stayed off rest_s (host seconds) between the two
    # runs, by a rest the campaign waited out or, on a host slow enough, by the time the first
    # run took to end and be classified (the schedule's rests: test_plan.py).
    for rest in saved["rests"]:
        assert 0 < rest["seconds"] <= 6.0
    assert bool(saved["rests"]) == ("resting" in output.getvalue())
    first, second = (read_session(folder / r["session"]) for r in saved["runs"])
    off = host_time_s(first, "output_off")
    assert host_time_s(second, "output_on") - off >= 6.0

    for record, volts in zip(saved["runs"], (14.0, 18.0), strict=True):
        data = read_session(folder / record["session"])
        assert float(data.metadata["supply_voltage_v"]) == volts
        assert data.metadata["campaign_run"] == Run(**record["run"]).run_id
        on = next(e for e in data.events if e.kind == "output_on")
        flick = next(e for e in data.events if e.kind == "flick")
        assert flick.detail["rad_s"] == 35.0 and flick.detail["applied_by"] == "twin"
        assert 0.0 <= flick.time - on.time < 0.5  # flicked with the forcing's start
        assert record["result"]["regime"]  # classified (a label or "unclassified")
        assert record["supply"]["reported_v"] == volts

    # The supply twin set the plant: the solenoid's current peaks higher at 18 V than at 14 V
    # (the plant's truth, from the campaign's twins: before the second run for the first, at
    # their close for the second).
    peaks = []
    for record, truth in zip(saved["runs"], truths, strict=True):
        data = read_session(folder / record["session"])
        assert data.metadata["simulated"] == "true"
        flicked = next(e for e in data.events if e.kind == "flick").detail["plant_time_s"]
        run = (truth.t >= flicked) & (truth.t <= flicked + 8.0)
        assert run.sum() > 1000
        peaks.append(float(np.max(np.abs(truth.states[run, 4]))))
    assert peaks[1] > peaks[0] * 1.1

    regimes = read_map_csv(outcome.map_path)
    assert set(regimes) == {(45.0, 4.0, 14.0), (45.0, 4.0, 18.0)}
    header = outcome.map_path.read_text().splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    assert (folder / "distribution-45deg.png").stat().st_size > 0
