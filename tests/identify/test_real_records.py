"""Real records of other labs' pendulums (`tests/data/real/`, see its README), imported with
`rig import csv` as their loggers wrote them and identified as plain pendulums with the
default settings. Nothing in them was made to suit `rig`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli import app
from rig.identify import IdentifySettings
from rig.identify.measured import prepare_run
from rig.identify.windows import plan_windows
from rig.recording import read_session

REAL = Path(__file__).resolve().parent.parent / "data" / "real"
CART = REAL / "cart-pendulum-free-swing" / "logged_angles.csv"
ROTARY = sorted((REAL / "rotary-arm-free-swing").glob("free_swing_0*.txt"))


def _import(arguments: list[str]) -> str:
    result = CliRunner().invoke(app, ["import", "csv", *arguments])
    assert result.exit_code == 0, result.output
    return result.output


def test_the_cart_pendulum_packets_held_start_and_fit(tmp_path: Path) -> None:
    session = tmp_path / "cart.mcap"
    output = _import([str(CART), "--time-col", "time_us", "--time-unit", "us", "--angle-col",
                      "angle", "--angle-unit", "counts:4000", "-o", str(session)])
    assert "10 segments" in output
    run = prepare_run(read_session(session), "cart", ("angle",))
    plan = plan_windows([run], 1.0, False, True, IdentifySettings().windows.min_windows)
    reasons = [s.reason for s in plan.left_out]
    assert reasons.count("a gap in the samples") == 9
    # The second release starts held near upright (2000 counts) for about 0.15 s.
    held = [s for s in plan.left_out if s.reason.startswith("held")]
    assert len(held) == 1 and 0.05 < held[0].t1 - held[0].t0 < 0.5
    assert not any("grew" in r for r in reasons)  # a free swing: it never gains energy

    report = tmp_path / "report"
    result = CliRunner().invoke(app, ["identify", str(session), "--experiment", "free-decay",
                                      "--report", str(report)])
    assert result.exit_code == 0, result.output
    document = json.loads((report / "report.json").read_text())
    analysis = document["residuals_after"]["angle"]
    floor = 2 * 3.141592653589793 / 4000 / 12**0.5
    assert analysis["rms"] < 4 * floor, analysis["rms"] / floor  # measured: 2.7× the floor
    rate = document["parameters"]["viscous_theta.rate"]
    assert rate["value"] > 5 * rate["stderr"]  # the swing decays: losses are found
    free = document["error_after"]["heldout"]["free_run"]
    assert free["horizon_s"] == pytest.approx(free["span_s"]) and free["span_s"] > 20
    assert free["angle_rms_rad"] < document["error_before"]["heldout"]["free_run"][
        "angle_rms_rad"]


@pytest.mark.parametrize("path", ROTARY, ids=[p.stem for p in ROTARY])
def test_the_rotary_arm_records_import_with_their_header_and_rate(path: Path,
                                                                  tmp_path: Path) -> None:
    session = tmp_path / "rotary.mcap"
    _import([str(path), "--skip-rows", "2", "--no-header", "--angle-col", "1",
             "--angle-unit", "deg", "--sample-rate", "1000", "-o", str(session)])
    data = read_session(session)
    assert data.angle is not None and len(data.angle.time) == 5000
    run = prepare_run(data, "rotary", ("angle",))
    plan = plan_windows([run], IdentifySettings().windows.free_decay_s, False, True,
                        IdentifySettings().windows.min_windows)
    # 5 s of free swing from the trigger on: all of it fitted, in windows short enough.
    assert [(s.t0, round(s.t1, 3)) for s in plan.stretches] == [(0.0, 4.999)]
    assert plan.length < 1.0 and plan.note
