"""Effects of the identification library added to the twins' plant (`[plant] effects`): the
plant then moves as the model with the effect does, and the instruments measure through the
sensor effects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.config.loading import ConfigError
from rig.config.rig import RigConfig
from rig.model import RigModel, simulate
from rig.waveforms import SwitchingWaveform
from sim_devices.clock import PlantClock
from sim_devices.config import Flick, PlantConfig, load_twins_config
from sim_devices.plant import Plant
from sim_devices.twin_rig import plant_model

SATURATION = "magnetic_saturation:saturation=0.0045"
FLICK = 3.0
DURATION = 1.0


def _plant(model: RigModel, config: PlantConfig) -> Plant:
    return Plant(model, config, PlantClock(1.0))


def _run(plant: Plant, waveform: SwitchingWaveform) -> tuple[np.ndarray, np.ndarray]:
    plant.set_drive(waveform, 0.0)
    rng = np.random.default_rng(7)
    t = 0.0
    while t < DURATION:  # in uneven steps, as the plant thread advances
        t += rng.uniform(1e-4, 0.03)
        plant.advance_to(t)
    truth = plant.truth()
    keep = truth.t <= DURATION
    return truth.t[keep], truth.states[keep]


def test_a_saturated_solenoid_moves_the_support_as_the_model_predicts() -> None:
    flicks = (Flick(at_s=0.0, dtheta_dot_rad_s=FLICK),)
    plain_config = PlantConfig(supply_voltage_v=18.0, flicks=flicks)
    saturated_config = PlantConfig(supply_voltage_v=18.0, flicks=flicks, effects=(SATURATION,))
    plain, saturated = plant_model(plain_config), plant_model(saturated_config)
    assert saturated.values["solenoid.saturation"] == 0.0045  # the standard term replaced
    waveform = SwitchingWaveform(np.r_[np.ones(30), np.zeros(70)], 400.0)  # 4 Hz, 30 % on
    grid, states = _run(_plant(saturated, saturated_config), waveform)
    with_effect = simulate(saturated, waveform, DURATION, flick=FLICK, sample_times=grid)
    without = simulate(plain, waveform, DURATION, flick=FLICK, sample_times=grid)
    predicted = with_effect.y - without.y
    assert np.abs(predicted).max() > 1e-4  # the effect is far above the plant's 1e-7 m error
    assert np.abs((states[:, 0] - without.y) - predicted).max() < 1e-7  # [m]
    assert np.abs(states[:, 2] - with_effect.theta).max() < 1e-6  # [rad]


def test_the_plant_runs_on_the_mains_frequency_it_is_given() -> None:
    config = PlantConfig(supply_voltage_v=18.0, mains_frequency_hz=49.9)
    model = plant_model(config)
    waveform = SwitchingWaveform(np.r_[np.ones(30), np.zeros(70)], 400.0)
    grid, states = _run(_plant(model, config), waveform)
    off_nominal = simulate(model, waveform, DURATION, sample_times=grid)
    nominal = simulate(model.with_values({"supply.frequency": 50.0}), waveform, DURATION,
                       sample_times=grid)
    assert np.abs(off_nominal.y - nominal.y).max() > 1e-5  # [m] the grid's 0.1 Hz shows
    assert np.abs(states[:, 0] - off_nominal.y).max() < 1e-7


def test_a_late_relay_switches_the_plant_as_the_model_predicts() -> None:
    """A relay that conducts 1.7 ms after it is commanded, the plant stepped so that every
    commanded closing falls 0.5 ms before the end of a step (its conduction in the next one:
    the plant crashed there): it moves as the model with the same delay."""
    flicks = (Flick(at_s=0.0, dtheta_dot_rad_s=FLICK),)
    config = PlantConfig(supply_voltage_v=18.0, flicks=flicks,
                         effects=("relay_turn_on_delay:delay=0.0017",))
    late = plant_model(config)
    waveform = SwitchingWaveform(np.r_[np.zeros(20), np.ones(30), np.zeros(50)], 400.0)
    plant = _plant(late, config)
    plant.set_drive(waveform, 0.0)
    closings = 0.05 + 0.25 * np.arange(4)
    steps = np.sort(np.r_[closings + 0.0005, np.random.default_rng(3).uniform(0, 1, 40), 1.0])
    for t in steps:
        plant.advance_to(float(t))
    truth = plant.truth()
    grid, states = truth.t[truth.t <= DURATION], truth.states[truth.t <= DURATION]
    predicted = simulate(late, waveform, DURATION, flick=FLICK, sample_times=grid)
    prompt = simulate(plant_model(PlantConfig(supply_voltage_v=18.0, flicks=flicks)),
                      waveform, DURATION, flick=FLICK, sample_times=grid)
    assert np.abs(predicted.y - prompt.y).max() > 1e-5  # the delay is visible
    assert np.abs(states[:, 0] - predicted.y).max() < 1e-7  # [m]


def test_sensor_effects_act_on_what_the_instruments_measure() -> None:
    config = PlantConfig(
        supply_voltage_v=18.0,
        flicks=(Flick(at_s=0.0, dtheta_dot_rad_s=FLICK),),
        effects=("laser_scale:gain_error=0.05", "encoder_latency:delay=0.002"),
    )
    plant = _plant(plant_model(config), config)
    _run(plant, SwitchingWaveform(np.r_[np.ones(30), np.zeros(70)], 400.0))
    times = np.sort(np.random.default_rng(2).uniform(0.2, 0.9, 300))
    true_y, measured_y = plant.measured("y", times)
    assert np.ptp(true_y) > 1e-3
    assert np.abs(measured_y - 1.05 * true_y).max() < 1e-8  # [m]
    true_theta, measured_theta = plant.measured("theta", times)
    earlier_theta = plant.states_at(times - 0.002)[:, 2]
    assert np.abs(true_theta - earlier_theta).max() > 1e-3  # a visible shift
    assert np.abs(measured_theta - earlier_theta).max() < 2e-5  # [rad], the interpolation's


def test_without_effects_the_instruments_measure_the_true_signal() -> None:
    config = PlantConfig()
    plant = _plant(plant_model(config), config)
    plant.advance_to(0.1)
    true, measured = plant.measured("y", np.linspace(0.0, 0.09, 20))
    assert np.array_equal(true, measured)


@pytest.mark.parametrize(
    ("spec", "complaint"),
    [
        ("magnetic_saturaton:saturation=0.0045", "unknown effect 'magnetic_saturaton'"),
        ("magnetic_saturation:saturaton=0.0045", "'saturaton=0.0045'"),
        ("magnetic_saturation:saturation=lots", "saturation must be a number"),
    ],
)
def test_a_bad_effect_spec_is_refused_naming_the_field_and_file(
    tmp_path: Path, spec: str, complaint: str
) -> None:
    path = tmp_path / "twins-bad.toml"
    path.write_text(f'[plant]\neffects = ["{spec}"]\n')
    with pytest.raises(ConfigError) as refused:
        load_twins_config(path)
    message = str(refused.value)
    assert str(path) in message
    assert "plant.effects" in message
    assert complaint in message


def test_the_default_rig_has_no_effect_terms() -> None:
    base = RigModel.from_config(RigConfig())
    model = plant_model(PlantConfig())
    assert [term.name for term in model.terms] == [term.name for term in base.terms]
