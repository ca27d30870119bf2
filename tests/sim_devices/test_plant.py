"""The plant: the model advanced in segments ending at the generator's exact edges, paced by
a clock, and read by interpolation at any device's sample times."""

from __future__ import annotations

import time

import numpy as np
import pytest

from rig.config.rig import RigConfig
from rig.model import RigModel, simulate
from rig.waveforms import SwitchingWaveform
from sim_devices.clock import PlantClock
from sim_devices.config import Flick, PlantConfig
from sim_devices.plant import Plant
from tests.sim_devices.twin_helpers import wait_for

FLICK = 6.0


@pytest.fixture(scope="module")
def model() -> RigModel:
    return RigModel.from_config(RigConfig()).with_voltage(18.0)


@pytest.fixture(scope="module")
def waveform() -> SwitchingWaveform:
    return SwitchingWaveform(np.r_[np.ones(30), np.zeros(70)], 400.0)  # 4 Hz, 30 % on


def _plant(model: RigModel, speed: float = 1.0, **config: object) -> Plant:
    flicks = (Flick(at_s=0.0, dtheta_dot_rad_s=FLICK),)
    return Plant(model, PlantConfig(flicks=flicks, **config), PlantClock(speed))  # type: ignore[arg-type]


def _advance_in_random_steps(plant: Plant, until: float, seed: int = 3) -> None:
    rng = np.random.default_rng(seed)
    t = 0.0
    while t < until:
        t += rng.uniform(1e-4, 0.03)
        plant.advance_to(t)


def test_plant_matches_the_batch_simulator(model: RigModel, waveform: SwitchingWaveform) -> None:
    plant = _plant(model)
    plant.set_drive(waveform, 0.0)
    _advance_in_random_steps(plant, 1.0)
    truth = plant.truth()
    grid = truth.t[truth.t <= 1.0]
    reference = simulate(model, waveform, duration=1.0, flick=FLICK, sample_times=grid)
    states = truth.states[: len(grid)]
    assert np.abs(states[:, 0] - reference.y).max() < 1e-7  # [m]
    assert np.abs(states[:, 2] - reference.theta).max() < 1e-6  # [rad]
    assert np.ptp(reference.y) > 1e-3  # the solenoid really moved the support
    expected_times, expected_levels = waveform.edges(1.0)
    edge_times, edge_levels = truth.conduction_edges
    assert (edge_times[1], edge_levels[1]) == (0.0, 1)  # on from the start
    inside = (edge_times > 0.0) & (edge_times < 1.0)
    assert np.array_equal(edge_times[inside], expected_times[1:])  # bit for bit
    assert np.array_equal(edge_levels[inside], expected_levels[1:])


def test_interpolated_states_between_grid_points(
    model: RigModel, waveform: SwitchingWaveform
) -> None:
    plant = _plant(model)
    plant.set_drive(waveform, 0.0)
    plant.advance_to(1.0)
    times = np.sort(np.random.default_rng(5).uniform(0.0, 0.99, 500))
    reference = simulate(model, waveform, duration=1.0, flick=FLICK, sample_times=times)
    states = plant.states_at(times)
    assert np.abs(states[:, 0] - reference.y).max() < 2e-7  # laser noise is 1.5e-6 m
    assert np.abs(states[:, 2] - reference.theta).max() < 2e-5  # encoder LSB is 1.5e-3 rad


def test_a_drive_change_never_rewrites_the_past(
    model: RigModel, waveform: SwitchingWaveform
) -> None:
    plant = _plant(model)
    plant.advance_to(0.5)
    effective = plant.set_drive(waveform, requested_time=0.2)
    assert effective == pytest.approx(0.5)
    plant.advance_to(0.8)
    edge_times, edge_levels = plant.truth().command_edges
    assert edge_times[1] == pytest.approx(0.5) and edge_levels[1] == 1
    assert plant.command_at(np.array([0.49, 0.51])).tolist() == [0, 1]
    # The waveform restarts at its point 0 there: off again 30 points later.
    assert edge_times[2] == pytest.approx(0.5 + 30 / 400.0)


def test_edges_of_a_drive_are_exact_across_windows(model: RigModel) -> None:
    waveform = SwitchingWaveform(np.r_[np.ones(3), np.zeros(4), np.ones(1), np.zeros(2)], 50.0)
    plant = _plant(model)
    plant.advance_to(0.3123)
    start = plant.set_drive(waveform, 0.0)  # asked for the past: starts at the horizon...
    assert start == pytest.approx(0.3122, abs=1e-12)  # ...a grid point, as the edges are
    expected_times, expected_levels = waveform.edges(2.5)
    for edge in expected_times:  # windows that end (and so start) right on the edges
        plant.advance_to(start + edge + 1e-9)
    plant.advance_to(3.0)
    times, levels = plant.truth().command_edges
    inside = (times >= start) & (times < start + 2.5)
    assert np.allclose(times[inside] - start, expected_times, rtol=0, atol=1e-12)
    assert np.array_equal(levels[inside], expected_levels)


def test_switching_off_drops_the_relay(model: RigModel, waveform: SwitchingWaveform) -> None:
    plant = _plant(model)
    plant.set_drive(waveform, 0.0)
    plant.advance_to(0.03)
    assert plant.set_drive(None, 0.03) == pytest.approx(0.03)
    plant.advance_to(0.5)
    truth = plant.truth()
    after = truth.t > 0.031
    assert np.all(truth.states[after, 4] == 0.0)  # no current without the relay
    assert truth.conduction_edges[1].tolist() == [0, 1, 0]


def test_a_kick_adds_to_the_angular_velocity(model: RigModel) -> None:
    plant = Plant(model, PlantConfig(), PlantClock())
    assert plant.kick(5.0, at=0.3001) == pytest.approx(0.3001)
    plant.advance_to(0.4)
    truth = plant.truth()
    before, after = truth.states[truth.t <= 0.3001][-1], truth.states[truth.t > 0.3001][0]
    assert after[3] - before[3] == pytest.approx(5.0, abs=0.02)
    assert truth.kicks == [(pytest.approx(0.3001), 5.0)]


def test_truth_since_a_time_holds_only_the_newer_states(model: RigModel) -> None:
    plant = Plant(model, PlantConfig(), PlantClock())
    plant.advance_to(1.0)
    full, recent = plant.truth(), plant.truth(since=0.8)
    assert recent.t[0] > 0.8 and recent.t[0] == pytest.approx(0.8002)
    assert np.array_equal(recent.states, full.states[full.t > 0.8])


def test_history_older_than_kept_is_refused(model: RigModel) -> None:
    plant = Plant(model, PlantConfig(truth_keep_s=0.5), PlantClock())
    plant.advance_to(2.0)
    plant.states_at(np.array([1.7]))
    with pytest.raises(ValueError, match="history"):
        plant.states_at(np.array([0.5]))


def test_paced_by_the_clock(model: RigModel) -> None:
    plant = Plant(model, PlantConfig(), PlantClock(speed=10.0))
    lead = plant.config.lead_s * plant.clock.speed
    plant.start()
    try:
        # The rate between two readings after the start (not from before it: building and
        # starting the plant take host time the clock may or may not count).
        wall_0, plant_0 = time.monotonic(), plant.clock.now()
        time.sleep(0.3)
        now, wall = plant.clock.now(), time.monotonic()
        wait_for(lambda: plant.horizon >= now)  # it keeps up with the clock...
        assert plant.horizon <= plant.clock.now() + lead + 2e-4  # ...and runs only lead_s ahead
    finally:
        plant.stop()
    rate = (now - plant_0) / (wall - wall_0)
    assert rate == pytest.approx(10.0, rel=0.05)  # ten plant seconds per second


def test_a_flick_after_output_on_and_the_mains_phase_at_switch_on(
    model: RigModel, waveform: SwitchingWaveform
) -> None:
    """A flick timed from output-on lands that long after the output really went on, which
    with `output_on_mains_phase_rad` is the first moment the mains reaches that phase: the
    session is then the same however long the twins took to start."""
    phase = 1.0
    config = PlantConfig(flicks=(Flick(after_output_on_s=0.2, dtheta_dot_rad_s=5.0),),
                         output_on_mains_phase_rad=phase)
    plant = Plant(model, config, PlantClock())
    plant.advance_to(0.1234)
    on = plant.set_drive(waveform, 0.1234)
    assert plant.kicks() == [(pytest.approx(on + 0.2), 5.0)]  # scheduled at switch-on
    omega = 2 * np.pi * model.values["supply.frequency"]
    assert 0.1234 <= on < 0.1234 + 2 * np.pi / omega
    assert np.cos(omega * on + model.values["supply.phase"] - phase) == pytest.approx(1.0)
    plant.set_drive(None, on + 0.1)
    later = plant.set_drive(waveform, on + 0.15)  # only the first switch-on waits
    assert later == pytest.approx(on + 0.15)
    plant.advance_to(on + 0.5)
    assert plant.truth().kicks == [(pytest.approx(on + 0.2), 5.0)]
    with pytest.raises(ValueError, match="either at_s or after_output_on_s"):
        Flick(at_s=1.0, after_output_on_s=1.0, dtheta_dot_rad_s=1.0)


def test_reset_puts_the_plant_back_at_rest_with_new_flicks(
    model: RigModel, waveform: SwitchingWaveform
) -> None:
    """A campaign's next run on the same plant: after a driven, flicked run and output-off the
    plant is put back hanging at rest, and the new flick falls that long after the next
    switch-on (at the set mains phase again), as on a fresh plant."""
    phase = 1.0
    config = PlantConfig(flicks=(Flick(after_output_on_s=0.2, dtheta_dot_rad_s=5.0),),
                         output_on_mains_phase_rad=phase)
    plant = Plant(model, config, PlantClock())
    on = plant.set_drive(waveform, 0.0)
    with pytest.raises(RuntimeError, match="output is on"):
        plant.reset()
    plant.set_drive(None, on + 1.0)
    plant.advance_to(on + 1.5)
    moved = plant.states_at(np.array([on + 1.5]))[0, :4] - model.rest_state()[:4]
    assert np.abs(moved).max() > 1e-3  # driven and flicked: away from rest
    since = plant.reset([Flick(after_output_on_s=0.3, dtheta_dot_rad_s=-7.0)])
    assert since >= on + 1.0
    assert plant.states_at(np.array([since]))[0] == pytest.approx(model.rest_state())
    assert [k for k in plant.kicks() if k[0] >= since] == []  # scheduled at the next switch-on
    plant.advance_to(since + 0.5)
    quiet = plant.states_at(np.linspace(since, since + 0.5, 50))
    assert np.abs(quiet - model.rest_state()).max() < 1e-9  # at rest, undriven, stays there
    again = plant.set_drive(waveform, since + 0.5)
    omega = 2 * np.pi * model.values["supply.frequency"]
    assert np.cos(omega * again + model.values["supply.phase"] - phase) == pytest.approx(1.0)
    assert [k for k in plant.kicks() if k[0] >= since] == [(pytest.approx(again + 0.3), -7.0)]
    plant.advance_to(again + 0.4)
    theta_dot = plant.states_at(np.array([again + 0.3 - 1e-3, again + 0.3 + 1e-3]))[:, 3]
    assert theta_dot[1] - theta_dot[0] == pytest.approx(-7.0, abs=0.3)
