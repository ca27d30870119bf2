"""The campaign's state file: read back as written; a save is atomic (a kill mid-write leaves
the previous state, never a torn one)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig.campaign.plan import Run
from rig.campaign.state import CampaignState, RunRecord, load_state, save_state, state_path


def _state() -> CampaignState:
    runs = [RunRecord(Run(i, 3.0, 14.0, flick, 1)) for i, flick in enumerate((15.0, 35.0), 1)]
    return CampaignState("c", "/x/campaign.toml", runs)


def test_state_round_trip(tmp_path: Path) -> None:
    state = _state()
    state.runs[0].status = "done"
    state.runs[0].result = {"regime": "RI", "kind": "rotation", "orbit": {"n": 1, "r": 1}}
    state.runs[1].attempts.append({"session": "runs/x.attempt-1.mcap", "outcome": "interrupted"})
    save_state(state, tmp_path)
    loaded = load_state(tmp_path)
    assert loaded == state
    assert [r.run_id for r in (x.run for x in loaded.to_do)] == [state.runs[1].run.run_id]
    assert loaded.cells_done() == (0, 1)


def test_a_torn_write_leaves_the_previous_state(tmp_path: Path) -> None:
    state = _state()
    save_state(state, tmp_path)
    before = state_path(tmp_path).read_text()
    # What a kill between writing the temporary file and the rename leaves behind:
    (tmp_path / "campaign.json.tmp").write_text(before[: len(before) // 2])
    assert load_state(tmp_path) == state
    state.runs[0].status = "done"
    save_state(state, tmp_path)  # the next save replaces the torn temporary file
    assert json.loads(state_path(tmp_path).read_text())["runs"][0]["status"] == "done"


def test_an_unreadable_state_is_said_plainly(tmp_path: Path) -> None:
    state_path(tmp_path).write_text('{"version": 1, "runs": [')
    with pytest.raises(ValueError, match="not a readable campaign state"):
        load_state(tmp_path)
    with pytest.raises(FileNotFoundError, match="no campaign here"):
        load_state(tmp_path / "elsewhere")
