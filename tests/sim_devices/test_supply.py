"""The supply twin: the plant takes its supply amplitude from it. Set before the drive, the
plant runs as one built at that voltage; turned mid-run, the past stays as it was and the
future follows the new voltage, as the batch simulator does from that state on."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.interfaces import SupplyVoltage
from rig.config.rig import RigConfig
from rig.model import RigModel, Simulation
from rig.waveforms import SwitchingWaveform
from sim_devices.clock import PlantClock
from sim_devices.config import PlantConfig
from sim_devices.plant import Plant
from sim_devices.supply import SupplyTwin

WAVEFORM = SwitchingWaveform(np.r_[np.ones(30), np.zeros(70)], 400.0)  # 4 Hz, 30 % on


def _plant(volts: float) -> Plant:
    model = RigModel.from_config(RigConfig()).with_voltage(volts)
    return Plant(model, PlantConfig(), PlantClock(1.0))


def test_supply_set_before_the_drive_is_the_plant_at_that_voltage() -> None:
    built = _plant(18.0)
    supplied = _plant(9.0)
    supply = SupplyTwin(supplied)
    assert isinstance(supply, SupplyVoltage)
    assert supply.set_voltage(18.0) == 18.0
    for plant in (built, supplied):
        plant.set_drive(WAVEFORM, 0.0)
        plant.advance_to(1.0)
    a, b = built.truth().states, supplied.truth().states
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[:, 4]).max() > 1.0  # the solenoid really drew current [A]


def test_supply_turned_mid_run_changes_only_the_future() -> None:
    plant = _plant(14.0)
    supply = SupplyTwin(plant)
    plant.set_drive(WAVEFORM, 0.0)
    plant.advance_to(0.5)
    past = plant.truth().states.copy()
    assert supply.set_voltage(22.0) == 22.0 == supply.voltage()
    at = supply.changes[-1][0]  # the plant time it took effect: the horizon
    assert at == pytest.approx(0.5)
    plant.advance_to(1.0)
    truth = plant.truth()
    np.testing.assert_array_equal(truth.states[: len(past)], past)
    # From the state at the change, a simulation at 22 V with the same relay edges.
    model = RigModel.from_config(RigConfig()).with_voltage(22.0)
    sim = Simulation(model, initial=past[-1], t0=at)
    times, levels = truth.conduction_edges
    sim.set_relay(bool(levels[times <= at][-1]))
    grid = truth.t[truth.t > at]
    states = []
    for edge, level in zip(times[times > at], levels[times > at], strict=True):
        inside = grid[(grid >= sim.time) & (grid < edge)]
        states.append(sim.advance(edge, inside))
        sim.set_relay(bool(level))
    states.append(sim.advance(grid[-1], grid[grid >= sim.time]))
    expected = np.concatenate(states)
    after = truth.states[truth.t > at]
    assert np.abs(expected[:, 0] - after[:, 0]).max() < 1e-7  # [m], as the plant's own test
    # ...and not what 14 V would have given: the support pulled visibly harder.
    assert np.abs(after[:, 4]).max() > np.abs(past[:, 4]).max() * 1.2
    with pytest.raises(ValueError, match="outside"):
        supply.set_voltage(-1.0)
