"""The calibration's plumbing: search coordinates, config edits, and the shipped TOML files."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.analysis.calibration import SPACE, Dimension, with_values
from rig.config.rig import RigConfig, load_rig_config
from rig.config.writing import rig_config_toml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_dimension_maps_the_unit_interval_onto_its_box() -> None:
    log_scale = Dimension("circuit.resistance", 0.25, 2.0, log=True)
    assert log_scale.value(0.0) == pytest.approx(0.25)
    assert log_scale.value(1.0) == pytest.approx(2.0)
    assert log_scale.value(0.5) == pytest.approx((0.25 * 2.0) ** 0.5)  # geometric middle
    linear = Dimension("stop.position", 0.01, 0.03, log=False)
    assert linear.value(linear.unit(0.017)) == pytest.approx(0.017)


def test_config_toml_round_trips(tmp_path: Path) -> None:
    edited = with_values(
        RigConfig(), {"stop.position": 0.0123, "pendulums.subtended_angle_deg": 90}
    )
    path = tmp_path / "rig.toml"
    path.write_text(rig_config_toml(edited, "a header\nof two lines"), encoding="utf-8")
    assert load_rig_config(path) == edited


def test_shipped_calibrations_differ_only_in_angle_and_name() -> None:
    loaded = {a: load_rig_config(CONFIGS / f"calibrated-{a}deg.toml") for a in (25, 45, 90)}
    for angle, config in loaded.items():
        assert config.pendulums.subtended_angle_deg == angle
        base = load_rig_config(CONFIGS / f"rig-{angle}deg.toml")
        calibrated = {d.path for d in SPACE}
        for section, fields in base.model_dump().items():
            if not isinstance(fields, dict):
                continue
            for name, value in fields.items():
                if f"{section}.{name}" not in calibrated:
                    assert getattr(getattr(config, section), name) == value, (section, name)
    for dimension in SPACE:
        section, name = dimension.path.split(".")
        shipped = {getattr(getattr(c, section), name) for c in loaded.values()}
        assert len(shipped) == 1  # one calibrated set for all three angles
        (value,) = shipped
        assert dimension.low <= value <= dimension.high
