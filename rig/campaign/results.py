"""What a campaign leaves beside its recordings: `regime-map.csv` in the columns of `rig sweep`
(written by the sweep's own code, so the two compare cell by cell), `runs.csv` with every run's
classification, and the distribution diagrams (rig.analysis.map_figures)."""

from __future__ import annotations

import csv
from pathlib import Path

from rig.analysis.sweep import cells_of, write_map_csv
from rig.campaign.classify import outcome_of
from rig.campaign.state import CampaignState

MAP_NAME = "regime-map.csv"
RUNS_NAME = "runs.csv"
RESULT_NAMES = (MAP_NAME, RUNS_NAME)  # beside the distribution diagrams
RUN_COLUMNS = (
    "run",
    "frequency_hz",
    "voltage_v",
    "voltage_set_v",
    "flick_rad_s",
    "repeat",
    "status",
    "regime",
    "kind",
    "orbit_n",
    "orbit_r",
    "rotation_rate_rev_per_s",
    "session",
)


def write_results(state: CampaignState, angle_deg: float, folder: Path, figures: bool) -> Path:
    """The map of the runs done so far (and with `figures` its distribution diagram)."""
    outcomes = [
        outcome_of(angle_deg, r.run.frequency_hz, r.run.voltage_v, r.run.flick_rad_s, r.result)
        for r in state.done
        if r.result is not None
    ]
    cells = cells_of(outcomes)
    path = folder / MAP_NAME
    write_map_csv(cells, path)
    with (folder / RUNS_NAME).open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(RUN_COLUMNS)
        for record in state.runs:
            result = record.result or {}
            orbit = result.get("orbit") or {}
            supply = record.supply or {}
            run = record.run
            writer.writerow(
                [
                    run.run_id,
                    f"{run.frequency_hz:g}",
                    f"{run.voltage_v:g}",
                    supply.get("reported_v", ""),
                    f"{run.flick_rad_s:g}",
                    run.repeat,
                    record.status,
                    result.get("regime", ""),
                    result.get("kind", ""),
                    orbit.get("n", ""),
                    orbit.get("r", ""),
                    result.get("rotation_rate_rev_per_s", ""),
                    record.session or "",
                ]
            )
    if figures and cells:
        from rig.analysis.map_figures import distribution_diagram

        distribution_diagram(
            {(c.frequency, c.voltage): c.regimes for c in cells},
            angle_deg,
            folder / f"distribution-{angle_deg:g}deg.png",
            title=f"Measured distribution diagram, 2φ = {angle_deg:g}° ({state.name})",
        )
    return path
