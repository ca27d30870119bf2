"""Session configs: the shipped ones load, their twins' laser sees the support's motion, and
mistakes are reported with the file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.config.loading import ConfigError
from rig.session.config import TWIN, SessionConfig, load_session_config
from tests.session.session_helpers import REPO

CONFIGS = sorted((REPO / "configs").glob("session-*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_shipped_session_configs_load(path: Path) -> None:
    config = load_session_config(path)
    waveform = config.waveform.build()
    assert waveform.n_points <= config.generator_config.memory_points
    assert config.rig_config is not None and config.rig_config.is_file()
    if "twin" in path.stem:
        assert config.uses_twins and config.twins_config.awg.command_table is not None
    else:
        assert not config.uses_twins
        assert TWIN not in (config.encoder_config.port, config.generator_config.resource)


def test_the_shipped_set_covers_the_three_profiles_and_the_rig() -> None:
    assert {p.stem for p in CONFIGS} >= {
        "session-twin-periodic",
        "session-twin-stochastic",
        "session-twin-chaotic",
        "session-rig",
    }


def test_errors_name_the_file_and_the_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        'duration_s = -5\nlead_in_s = 1\n[waveform]\nkind = "square"\nfrequency = 4\n'
        "[thermal]\nmax_on_s = 900\nrest_minutes = 10\n"
    )
    with pytest.raises(ConfigError) as raised:
        load_session_config(path)
    message = str(raised.value)
    assert str(path) in message
    assert "duration_s" in message and "greater than 0" in message
    assert "thermal.rest_minutes: unknown key" in message


def test_instrument_files_and_relative_paths_resolve_from_the_config(tmp_path: Path) -> None:
    (tmp_path / "laser.toml").write_text('port = "/dev/ttyUSB7"\nmeasuring_range_mm = 50.0\n')
    (tmp_path / "points.txt").write_text("L 1000,L 1000,L    0,L    0,")
    path = tmp_path / "session.toml"
    path.write_text(
        'duration_s = 10\nlaser = "laser.toml"\n'
        '[waveform]\nkind = "point-file"\npath = "points.txt"\npoint_rate = 4.0\n'
    )
    config = load_session_config(path)
    assert config.laser_config.port == "/dev/ttyUSB7"
    assert config.laser_config.measuring_range_mm == 50.0
    assert list(config.waveform.build().levels) == [1, 1, 0, 0]


TWIN_CONFIGS = [path for path in CONFIGS if "twin" in path.stem]


def _support_motion_mm(config: SessionConfig) -> np.ndarray:
    """The model's support displacement [mm] through the session with the output on: the
    waveform from its start, the twins' scripted flicks, at the laser's 2.5 kHz."""
    from rig.config.rig import load_rig_config
    from rig.model import RigModel, Simulation

    assert config.rig_config is not None
    plant = config.twins_config.plant
    model = RigModel.from_config(load_rig_config(config.rig_config))
    if plant.supply_voltage_v is not None:
        model = model.with_voltage(plant.supply_voltage_v)
    edges, levels = config.waveform.build().edges(config.duration_s)
    # Time 0 is output-on here: a flick timed from it, or one at a plant time, taken as such.
    flicks = [(f.after_output_on_s if f.at_s is None else f.at_s, f.dtheta_dot_rad_s)
              for f in plant.flicks]
    changes = sorted(
        [(float(t), "relay", float(level)) for t, level in zip(edges, levels, strict=True)]
        + [(at, "kick", kick) for at, kick in flicks if at is not None and at < config.duration_s]
        + [(config.duration_s, "end", 0.0)]
    )
    simulation = Simulation(model, initial=np.zeros(5), t0=0.0)
    grid = np.arange(0.0, config.duration_s, 1 / 2500)
    states = []
    for at, change, value in changes:
        if at > simulation.time:
            inside = grid[(grid > simulation.time) & (grid <= at)]
            states.append(simulation.advance(at, inside))
        if change == "relay":
            simulation.set_relay(value > 0)
        elif change == "kick":
            simulation.kick(value)
    return np.concatenate(states)[:, 0] * 1e3


@pytest.mark.parametrize("path", TWIN_CONFIGS, ids=[p.stem for p in TWIN_CONFIGS])
def test_the_twins_laser_is_set_up_to_see_the_support_move(path: Path) -> None:
    """As an experimenter sets the sensor: the support's motion in each shipped twin session
    stays within the laser's range (at mid-range an ILD1700-20 saw only ±10 mm, and half of
    every stroke read "too far")."""
    config = load_session_config(path)
    sensor = config.twins_config.laser
    y_mm = _support_motion_mm(config)
    # The support really moves (millimetres even at the 5 V of the identification sessions),
    # so being in range says something.
    assert np.ptp(y_mm) > 2.0
    from_start_of_range = sensor.rest_distance_mm + sensor.direction * y_mm
    from_start_of_range -= sensor.start_of_range_mm
    outside = (from_start_of_range < 0) | (from_start_of_range > sensor.measuring_range_mm)
    # Few: none for the periodic and stochastic sessions; the chaotic one's longest
    # off-stretches swing the support down past the 50 mm sensor's reach for about 1 %.
    assert outside.mean() < 0.02, f"{outside.mean():.2%} of the samples out of range"
    # The driver is told the twin's range (its digits mean mm only through it).
    from rig.session.instruments import TwinAddresses, with_twin_addresses

    addressed = with_twin_addresses(
        config, TwinAddresses("/dev/null", "/dev/null", "TCPIP::x"), config.twins_config
    )
    assert addressed.laser_config.measuring_range_mm == sensor.measuring_range_mm
