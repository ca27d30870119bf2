"""Sweeps: the task grid, and `rig sweep --compare` printing one score line per thesis table
(the Dask path and the CSV round trip are in test_sweep_dask.py)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.analysis.sweep import SweepPlan, plan_tasks
from rig.analysis.thesis_tables import THESIS_TABLES
from rig.cli import app
from rig.config.rig import load_rig_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SMALL = SweepPlan(
    frequencies_hz=(3.0, 5.0),
    voltages_v=(18.0,),
    flicks_rad_s=(5.0, 30.0),
    duration_s=25.0,
    sample_rate_hz=200.0,
)


def test_tasks_cover_the_grid() -> None:
    rigs = [load_rig_config(CONFIGS / f"rig-{angle}deg.toml") for angle in (25, 90)]
    tasks = plan_tasks(rigs, SMALL)
    assert len(tasks) == 2 * 2 * 1 * 2
    assert {t.angle for t in tasks} == {25.0, 90.0}
    assert {(t.frequency, t.flick) for t in tasks} == {
        (3.0, 5.0),
        (3.0, 30.0),
        (5.0, 5.0),
        (5.0, 30.0),
    }


def _write_map(path: Path, angle: float, changes: dict[tuple[float, float], str]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "subtended_angle_deg",
                "frequency_hz",
                "voltage_v",
                "regimes",
                "runs",
                "unclassified",
                "per_flick",
            ]
        )
        for (f, v), seen in sorted(THESIS_TABLES[angle].cells.items()):
            regimes = changes.get((f, v), "/".join(sorted(seen)))
            writer.writerow([angle, f, v, regimes, 1, 0, f"5={regimes}"])


def test_compare_prints_one_score_per_table(tmp_path: Path) -> None:
    """Table 6.2 copied with one cell changed from OII/TC to OII: (31 + 1/2) / 32."""
    path = tmp_path / "map.csv"
    _write_map(path, 45.0, {(3.0, 18.0): "OII"})
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["sweep", "--from-csv", str(path), "--compare", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    (line,) = [x for x in result.stdout.splitlines() if x.startswith("table=")]
    fields = dict(part.split("=") for part in line.split())
    assert fields["table"] == "6.2" and fields["angle"] == "45"
    assert float(fields["score"]) == pytest.approx(31.5 / 32, abs=5e-4)
    assert (out / "agreement-table-6.2.png").stat().st_size > 10_000
    assert (out / "distribution-45deg.png").stat().st_size > 10_000


def test_compare_against_a_measured_map(tmp_path: Path) -> None:
    """A campaign's map as the reference: the same score, cell by cell. The measured map has
    three cells, one left blank (no run classified: not scored); of the two scored the
    simulated map agrees fully on one and half on the other: (1 + 1/2) / 2."""
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    header = "subtended_angle_deg,frequency_hz,voltage_v,regimes,runs,unclassified,per_flick"
    (campaign / "regime-map.csv").write_text(
        f"{header}\n45,3,14,,2,2,5=unclassified:rest;30=unclassified:mixed\n"
        "45,4,14,RI,2,0,5=RI;30=RI\n45,5,14,OI/TC,2,0,5=OI;30=TC\n"
    )
    simulated = tmp_path / "simulated.csv"
    simulated.write_text(
        f"{header}\n45,3,14,OI,1,0,5=OI\n45,4,14,RI,1,0,5=RI\n45,5,14,TC,1,0,5=TC\n"
    )
    out = tmp_path / "out"
    arguments = ["sweep", "--from-csv", str(simulated), "--compare", "--out", str(out)]
    result = CliRunner().invoke(app, [*arguments, "--reference", str(campaign)])
    assert result.exit_code == 0, result.output
    (line,) = [x for x in result.stdout.splitlines() if x.startswith("table=")]
    fields = dict(part.split("=") for part in line.split())
    assert (fields["table"], fields["angle"], fields["cells"]) == ("campaign", "45", "2")
    assert float(fields["score"]) == pytest.approx(0.75, abs=5e-4)
    assert (out / "agreement-reference-45deg.png").stat().st_size > 10_000
    without_compare = [a for a in arguments if a != "--compare"]
    result = CliRunner().invoke(app, [*without_compare, "--reference", str(campaign)])
    assert result.exit_code == 2 and "give --compare too" in result.output
