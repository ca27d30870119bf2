"""What a stopped campaign left, settled on resume without running anything: a run killed
after its recording was finished but before the state said so is classified from that
recording and never run again; a recording that stopped short is set aside as an attempt."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from rig.campaign.runner import CampaignRunner, load_campaign, start_campaign
from rig.campaign.state import save_state
from rig.recording import write_session
from rig.session_data import AngleStream, Event, SessionData
from tests.campaign.campaign_helpers import write_twin_campaign

RATE_HZ = 370.0
FORCING_HZ = 4.0


def _rotating_recording(path: Path, completed: bool) -> None:
    """The pendulum going round once per switching period (RI, (1,1)), 40 s."""
    t = np.arange(0.0, 40.0, 1.0 / RATE_HZ)
    angle = 2 * np.pi * FORCING_HZ * t + 0.3 * np.sin(2 * np.pi * FORCING_HZ * t)
    counts = np.round(angle / (2 * np.pi) * 1024).astype(np.int64) % 1024
    data = SessionData(
        start_time_ns=1_700_000_000_000_000_000,
        angle=AngleStream(t, t, counts, angle),
        events=[Event(40.0, "session_end", {"completed": completed})],
    )
    write_session(path, data)


def test_finished_but_unmarked_runs_are_kept_and_short_ones_set_aside(tmp_path: Path) -> None:
    config_path = write_twin_campaign(tmp_path, 5.0, frequencies="4.0", flicks="15.0, 35.0")
    folder = tmp_path / "out"
    start_campaign(config_path, folder)
    config, state = load_campaign(folder)
    finished, short = state.runs
    for record, completed in ((finished, True), (short, False)):
        record.status, record.session = "running", f"runs/{record.run.run_id}.mcap"
        _rotating_recording(folder / record.session, completed)
    save_state(state, folder)
    # A stop from the start: the leftovers are settled, then nothing more is run.
    runner = CampaignRunner(config, state, folder, console=Console(file=io.StringIO()), live=False)
    runner.request_stop("stopped by the test")
    outcome = runner.run()
    assert outcome.done == 1
    assert finished.status == "done" and finished.attempts == []
    assert finished.result is not None and finished.result["regime"] == "RI"
    assert finished.result["orbit"] == {"n": 1, "r": 1}
    assert short.status == "pending"
    assert [a["outcome"] for a in short.attempts] == ["recording stopped short"]
    assert (folder / short.attempts[0]["session"]).is_file()
    assert not (folder / f"runs/{short.run.run_id}.mcap").exists()  # free for its rerun
    assert "RI" in (folder / "regime-map.csv").read_text()


def test_force_keeps_the_earlier_campaign_until_the_new_one_is_complete(tmp_path: Path) -> None:
    config_path = write_twin_campaign(tmp_path, 5.0, frequencies="4.0", flicks="35.0")
    folder = tmp_path / "out"
    start_campaign(config_path, folder)
    (folder / "runs" / "earlier.mcap").write_text("an earlier campaign's recording\n")
    with pytest.raises(FileExistsError, match="--resume"):
        start_campaign(config_path, folder)
    start_campaign(config_path, folder, force=True)
    kept = folder / "replaced" / "runs" / "earlier.mcap"
    assert kept.read_text() == "an earlier campaign's recording\n"
    assert not (folder / "runs" / "earlier.mcap").exists()
    config, state = load_campaign(folder)
    (record,) = state.runs
    record.status, record.session = "running", f"runs/{record.run.run_id}.mcap"
    _rotating_recording(folder / record.session, completed=True)
    save_state(state, folder)
    runner = CampaignRunner(config, state, folder, console=Console(file=io.StringIO()), live=False)
    assert runner.run().done == 1  # complete (the leftover kept): the earlier one goes now
    assert not (folder / "replaced").exists()
