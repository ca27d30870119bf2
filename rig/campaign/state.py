"""The campaign's state file (`DIR/campaign.json`): every planned run with its status, its
recording and its classification, and every interrupted attempt. Written atomically (a
temporary file, fsynced, renamed over the old one, the folder fsynced), so a kill at any
moment leaves either the old state or the new one, never half of one.

A run is `pending`, `running` (its session started: on resume its recording decides what
happened), `done` (recorded its full duration and classified; never run again) or `failed`
(the session stopped on a fault; run again on resume)."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from rig.campaign.plan import Run

STATE_NAME = "campaign.json"
STATE_VERSION = 1
Status = Literal["pending", "running", "done", "failed"]


@dataclass
class RunRecord:
    run: Run
    status: Status = "pending"
    session: str | None = None  # the recording, relative to the campaign folder
    result: dict[str, Any] | None = None  # the classification (regime, orbit, rotation)
    attempts: list[dict[str, str]] = field(default_factory=list)  # interrupted or failed ones
    supply: dict[str, Any] | None = None  # the voltage as set, and how
    started_unix: float | None = None  # when its (last) session began
    wall_s: float | None = None  # host seconds from then to its classification saved


@dataclass
class CampaignState:
    name: str
    config_file: str  # the campaign config as given (absolute)
    runs: list[RunRecord]
    rests: list[dict[str, float]] = field(default_factory=list)  # {start_unix, seconds}
    stops: list[dict[str, str]] = field(default_factory=list)  # how earlier processes ended

    def record(self, run_id: str) -> RunRecord:
        for record in self.runs:
            if record.run.run_id == run_id:
                return record
        raise KeyError(run_id)

    @property
    def done(self) -> list[RunRecord]:
        return [r for r in self.runs if r.status == "done"]

    @property
    def to_do(self) -> list[RunRecord]:
        return [r for r in self.runs if r.status != "done"]

    def cells_done(self) -> tuple[int, int]:
        """(cells whose every run is done, cells)."""
        cells: dict[tuple[float, float], bool] = {}
        for record in self.runs:
            cells[record.run.cell] = cells.get(record.run.cell, True) and record.status == "done"
        return sum(cells.values()), len(cells)


def state_path(folder: Path) -> Path:
    return folder / STATE_NAME


def save_state(state: CampaignState, folder: Path) -> None:
    path = state_path(folder)
    payload = {"version": STATE_VERSION, **asdict(state)}
    temporary = path.with_name(path.name + ".tmp")
    with temporary.open("w", encoding="utf-8") as handle:
        json.dump(payload, handle, indent=1)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself survives a power cut
    finally:
        os.close(directory)


def load_state(folder: Path) -> CampaignState:
    path = state_path(folder)
    if not path.is_file():
        raise FileNotFoundError(f"{folder}: no campaign here (no {STATE_NAME})")
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        if raw.get("version") != STATE_VERSION:
            raise ValueError(f"unknown version {raw.get('version')!r}")
        runs = [
            RunRecord(
                run=Run(**item["run"]),
                status=item["status"],
                session=item["session"],
                result=item["result"],
                attempts=list(item["attempts"]),
                supply=item["supply"],
                started_unix=item["started_unix"],
                wall_s=item["wall_s"],
            )
            for item in raw["runs"]
        ]
        return CampaignState(
            raw["name"], raw["config_file"], runs, list(raw["rests"]), list(raw["stops"])
        )
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path}: not a readable campaign state ({error})") from None
