"""A plain compound pendulum from another rig, logged to CSV: `rig import csv` then
`rig identify` with no rig config. The parameters a user expects are the natural frequency
and the losses per unit inertia; an undeclared quadratic drag is found."""

from __future__ import annotations

import json
import math

import numpy as np
from typer.testing import CliRunner

from rig.cli import app
from rig.identify import LIBRARY, Instruments, record
from rig.model import RigModel
from tests.identify.sessions import assert_explained, config_with, noise_rms

# Another rig: one bob on a rod, 12-bit encoder logged in degrees, 200 samples/s.
BOB = {"m1": 0.12, "l1": 0.11, "j1": 2.0e-4, "m2": 0.02, "l2": 0.05, "j2": 1.0e-5,
       "subtended_angle_deg": 0.0}
VISCOUS, COULOMB, DRAG = 2e-5, 2.5e-4, 6e-6
DURATION = 25.0


def _pendulum() -> tuple[RigModel, float]:
    model = RigModel.from_config(config_with(pendulums=BOB)).clamped("support").with_values(
        {"viscous_theta.c": VISCOUS, "coulomb.sigma_theta": COULOMB})
    model = LIBRARY["drag_theta"].apply(model, {"coefficient": DRAG})
    inertia = (BOB["j1"] + BOB["j2"] + BOB["m1"] * BOB["l1"] ** 2
               + BOB["m2"] * BOB["l2"] ** 2)
    return model, inertia


def test_plain_pendulum_from_csv(tmp_path) -> None:
    model, inertia = _pendulum()
    instruments = Instruments(encoder_rate_hz=200.0, counts_per_rev=4096, magnet_zero_rad=2.1,
                              displacement=False)
    initial = np.array([0.0, 0.0, math.radians(100.0), 0.0, 0.0])
    data = record(model, None, DURATION, instruments, initial=initial, seed=21)
    csv_path = tmp_path / "decay.csv"
    rows = np.column_stack([data.angle.time, np.degrees(data.angle.angle)])
    np.savetxt(csv_path, rows, delimiter=",", header="t_s,angle_deg", comments="",
               fmt=("%.4f", "%.5f"))

    runner = CliRunner()
    session = tmp_path / "decay.mcap"
    imported = runner.invoke(app, ["import", "csv", str(csv_path), "-o", str(session),
                                   "--time-col", "t_s", "--angle-col", "angle_deg",
                                   "--angle-unit", "deg"])
    assert imported.exit_code == 0, imported.output
    report = tmp_path / "report"
    identified = runner.invoke(app, ["identify", str(session), "--experiment", "free-decay",
                                     "--report", str(report)])
    assert identified.exit_code == 0, identified.output
    document = json.loads((report / "report.json").read_text())
    assert (report / "report.md").exists() and (report / "fit.png").exists()

    assert [e["name"] for e in document["effects_added"]] == ["drag_theta"]
    assert document["effects_added"][0]["category"] == "friction"
    moment = BOB["m1"] * BOB["l1"] + BOB["m2"] * BOB["l2"]
    truth = {
        "pendulum.natural_frequency": math.sqrt(9.81 * moment / inertia) / (2 * math.pi),
        "viscous_theta.rate": VISCOUS / inertia,
        "coulomb.deceleration": COULOMB / inertia,
        "drag_theta.coefficient_per_inertia": DRAG / inertia,
    }
    for name, value in truth.items():
        entry = document["parameters"][name]
        assert abs(entry["value"] - value) <= 3 * entry["stderr"], (name, entry, value)
    before = document["error_before"]["heldout"]["angle_rms_rad"]
    after = document["error_after"]["heldout"]["angle_rms_rad"]
    heldout = [(w["t0"], w["t1"]) for w in document["windows"]["intervals"] if w["heldout"]]
    noise = noise_rms(model, data, "angle", DURATION, initial=initial, within=heldout)
    assert_explained(before, after, noise)
    # Over whole held-out stretches from one state each, the drag found shows too.
    free = [document[f"error_{when}"]["heldout"]["free_run"] for when in ("before", "after")]
    assert free[1]["angle_rms_rad"] < free[0]["angle_rms_rad"]
    assert free[1]["horizon_s"] == free[1]["span_s"] > 0.5 * DURATION
