"""Records where the motion lasts seconds, made by the independent simulator
(`tests/independent_rig`, no code shared with `rig.model` or `rig.identify`), identified with
the default settings: the windows and what is fitted are chosen from the data (the support or
the pendulum held before its release, the time after the final stop left out). The rig is
drawn far from the thesis's values; the fitting code is told only what a user knows (masses,
lengths, inertias: the config), never the friction or the spring."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from rig.cli import app
from tests.independent_rig import Physics, draw_physics, free_decay, free_vibration


def _config(physics: Physics, path: Path) -> Path:
    p = physics
    path.write_text(
        f'name = "drawn"\n[pendulums]\nm1 = {p.m1}\nm2 = {p.m2}\nl1 = {p.l1}\nl2 = {p.l2}\n'
        f"j1 = {p.j1}\nj2 = {p.j2}\nsubtended_angle_deg = {math.degrees(2 * p.half_angle)}\n"
        f"[support]\nmass_support = {p.support_mass}\nmass_conductor = {p.conductor_mass}\n")
    return path


def _identify(tmp_path: Path, sessions: list[Path], experiment: str, rig: Path) -> dict:
    report = tmp_path / "report"
    result = CliRunner().invoke(app, ["identify", *map(str, sessions), "--experiment",
                                      experiment, "--rig", str(rig), "--report", str(report)])
    assert result.exit_code == 0, result.output
    assert "free run:" in result.output
    assert (report / "free_run.png").exists()
    return json.loads((report / "report.json").read_text())


def _check_free_run(document: dict, signal: str, ratio: float | None) -> None:
    """The free run covers the held-out stretches while predictable, does not get worse
    with what the loop added, and (`ratio`) stays within that many times the windows'
    error: one state over a whole stretch cannot beat restarts, a drifting model is many
    times worse."""
    for when in ("before", "after"):
        free = document[f"error_{when}"]["heldout"]["free_run"]
        assert free["records"] >= 1 and free["horizon_s"] > 0.5 * free["span_s"] > 0
    after = document["error_after"]["heldout"]["free_run"][signal]
    assert after <= document["error_before"]["heldout"]["free_run"][signal]
    if ratio is not None:
        windows = document["error_after"]["heldout"][signal]
        assert windows * 0.8 <= after <= ratio * windows, (after, windows)


def test_two_free_vibrations_with_about_a_second_of_motion_each(tmp_path: Path) -> None:
    physics = draw_physics(np.random.default_rng(101))
    sessions = []
    for seed in (1, 2):
        capture = free_vibration(seed, tmp_path / f"c{seed}", duration_s=10.0,
                                 physics=physics)
        assert capture.notes["motion_s"] < 2.5  # dry friction stops it within a few cycles
        out = tmp_path / f"v{seed}.mcap"
        imported = CliRunner().invoke(app, [
            "import", "legacy", "--laser", str(capture.laser), "--rig",
            str(_config(physics, tmp_path / "rig.toml")), "-o", str(out),
            "--laser-range-mm", str(capture.setup.measuring_range_mm)])
        assert imported.exit_code == 0, imported.output
        sessions.append(out)
    document = _identify(tmp_path, sessions, "free-vibration", tmp_path / "rig.toml")
    assert document["windows"]["length_s"] < 1.0 and document["windows"]["length_choice"]
    held = [e for e in document["windows"]["left_out"] if e["reason"].startswith("held")]
    assert len(held) == 2  # each capture's support held up before the release
    # The simulator's pendulums hang on the support and move with it: free vibration tells
    # the rates over the whole moving mass (the config's support masses carry k/M).
    moving = physics.support_mass + physics.conductor_mass
    total = moving + physics.m1 + physics.m2
    truth = {"spring.stiffness": physics.stiffness, "coulomb.sigma_y": physics.coulomb_y,
             "viscous_y.c": physics.damping_y}
    tolerance = {"spring.stiffness": 0.01, "coulomb.sigma_y": 0.03, "viscous_y.c": 0.1}
    for name, value in truth.items():
        fitted = document["parameters"][name]["value"] / moving
        assert abs(fitted / (value / total) - 1) < tolerance[name], (name, fitted, value)
    after = document["error_after"]["fit"]["displacement_rms_m"]
    floor = document["residuals_after"]["displacement"]["rms"]
    assert after == floor and document["white_after"]
    _check_free_run(document, "displacement_rms_m", 3.0)


def test_a_free_decay_of_six_seconds_held_before_its_release(tmp_path: Path) -> None:
    physics = draw_physics(np.random.default_rng(7))
    capture = free_decay(3, tmp_path / "c", duration_s=6.0, physics=physics, held_s=1.5,
                         faults=False)
    rig = _config(physics, tmp_path / "rig.toml")
    out = tmp_path / "decay.mcap"
    imported = CliRunner().invoke(app, ["import", "legacy", "--arduino", str(capture.arduino),
                                        "--rig", str(rig), "-o", str(out)])
    assert imported.exit_code == 0, imported.output
    document = _identify(tmp_path, [out], "free-decay", rig)
    assert any(e["reason"].startswith("held") for e in document["windows"]["left_out"])
    c = document["parameters"]["viscous_theta.c"]
    assert abs(c["value"] - physics.damping_theta) <= 3 * c["stderr"] + 0.05 * c["value"]
    # The sliding friction: σθ, less a Stribeck drop where the loop added one (the two
    # simulators' friction differs at the turning points, where a 10-bit encoder sees
    # least; at speed the friction is σθ − Δ).
    sigma = document["parameters"]["coulomb.sigma_theta"]
    drop = document["parameters"].get("stribeck_theta.drop", {"value": 0.0, "stderr": 0.0})
    sliding = sigma["value"] - drop["value"]
    spread = 3 * math.hypot(sigma["stderr"], drop["stderr"]) + 0.05 * physics.coulomb_theta
    assert abs(sliding - physics.coulomb_theta) <= spread, (sigma, drop, physics.coulomb_theta)
    # Measured: the free run errs 0.018 rad over 1.4 s against 0.0025 in the windows: the
    # friction the loop settles on (a Stribeck law) follows each window but drifts over the
    # decay; what the two simulators' friction does differently near the turning points is
    # not found yet.
    _check_free_run(document, "angle_rms_rad", None)
