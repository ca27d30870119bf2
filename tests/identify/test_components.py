"""The pieces under the loop: the solver's covariance, the relay terms, edge snapping, the
superset model's equivalence with the model built through the term interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.identify import LIBRARY, Instruments, identify, record
from rig.identify.equation_error import mains_drift
from rig.identify.evaluation import Point
from rig.identify.loop import final_model, strength_sigmas
from rig.identify.measured import (
    Run,
    Signal,
    lattice_edges,
    switching_edges,
    trimmed_difference_noise,
)
from rig.identify.solver import (
    Blocks,
    Bounds,
    bartlett_long_run,
    covariance,
    levenberg_marquardt,
)
from rig.identify.windows import make_window
from rig.waveforms import square
from tests.identify.sessions import (
    FREE_DECAY_START,
    config_with,
    free_decay_initial,
    free_decay_truth,
)


def test_a_quantised_angle_s_noise_floor_includes_its_reading_noise() -> None:
    """A 12-bit angle swinging at 2 kHz, read with Gaussian noise of 0, 0.3 and 1 LSB before
    rounding: the floor is the total error's standard deviation, √(LSB²/12 + σ²), within
    8 % (the median-based estimate reads 1.3× too high at 0.3 LSB, 1.8× without noise)."""
    lsb = 2 * np.pi / 4096
    t = np.arange(0.0, 20.0, 5e-4)
    angle = 0.3 * np.sin(2 * np.pi * 0.9 * t) + 0.05 * np.sin(2 * np.pi * 3.1 * t)
    rng = np.random.default_rng(2)
    for noise_lsb in (0.0, 0.3, 1.0):
        read = lsb * np.round(angle / lsb + rng.normal(0.0, noise_lsb, len(t)) if noise_lsb
                              else angle / lsb)
        expected = lsb * np.sqrt(1 / 12 + noise_lsb**2)
        assert abs(trimmed_difference_noise(read) / expected - 1) < 0.08


def test_a_pendulum_held_by_friction_on_a_moving_support_is_left_out_of_its_window() -> None:
    """A 12-bit angle read with 0.3 LSB of noise while held still (its readings span 2 LSB)
    beside a support that moves: the window keeps the displacement and leaves the angle out
    at its median level. An angle swinging by 4 LSB stays in, and a window where nothing
    moves is not used at all."""
    lsb = 2 * np.pi / 4096
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 1.0, 5e-4)
    floor = lsb * np.sqrt(1 / 12 + 0.3**2)

    def window(angle: np.ndarray, support_moves: bool):
        read = lsb * np.round(angle / lsb + rng.normal(0.0, 0.3, len(t)))
        y = 1e-3 * np.sin(2 * np.pi * 3 * t) if support_moves else np.zeros(len(t))
        y = y + rng.normal(0.0, 1e-6, len(t))
        run = Run("s", {"angle": Signal("angle", t, read, floor, lsb),
                        "displacement": Signal("displacement", t, y, 1e-6)},
                  np.array([0.0]), np.array([0]))
        return make_window(0, run, 0.0, 1.0, 0), read

    held, read = window(np.full(len(t), 0.0402), support_moves=True)
    assert held is not None and np.ptp(read) <= 2.5 * lsb
    assert set(held.resting) == {"angle"} and len(held.rows["angle"]) == 0
    assert held.resting["angle"] == np.median(read)
    assert len(held.rows["displacement"]) == len(t)
    swinging, _ = window(0.0402 + 2 * lsb * np.sin(2 * np.pi * 2 * t), support_moves=True)
    assert swinging is not None and not swinging.resting
    assert len(swinging.rows["angle"]) == len(t)
    assert window(np.full(len(t), 0.0402), support_moves=False)[0] is None


def test_bartlett_long_run_is_its_definition() -> None:
    """The FFT form equals the sum over lags as written, for lag windows shorter and longer
    than the stretch (correlated scores, several columns)."""
    rng = np.random.default_rng(11)
    for rows, columns, lags in ((500, 4, 37), (60, 3, 400), (3, 1, 5), (1, 2, 4)):
        scores = np.cumsum(rng.normal(size=(rows, columns)), axis=0)
        expected = scores.T @ scores
        for lag in range(1, min(lags, rows - 1) + 1):
            cross = scores[lag:].T @ scores[:-lag]
            expected += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
        np.testing.assert_allclose(bartlett_long_run(scores, lags), expected,
                                   rtol=1e-10, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("drift_hz", [-0.37, -0.061, 0.0, 0.143, 0.42])
def test_the_mains_drift_is_read_off_the_local_phases(drift_hz: float) -> None:
    """Equation errors whose best phase moves as φ0 + 2π·Δf·t (modulo π, as the pull sees
    it), with noise and three seconds that point anywhere: Δf and φ0 come back, well inside
    the basin of the least squares that refines them (±π/4 at the session's ends)."""
    rng = np.random.default_rng(3)
    grid = np.linspace(-math.pi, math.pi, 12, endpoint=False)
    t = np.arange(0.0, 20.0, 1e-3)
    phase0 = 0.9
    local = phase0 + 2 * math.pi * drift_hz * t
    for second in (3, 11, 17):  # stretches that prefer a phase of their own
        local[(t >= second) & (t < second + 1)] = rng.uniform(0, math.pi)
    residuals = [np.sqrt(1.2 - np.cos(2 * (g - local)) + 0.3 * rng.random(len(t)))
                 for g in grid]
    drift, phase = mains_drift(t, residuals, grid)
    assert abs(drift - drift_hz) < 2e-3
    assert abs(math.remainder(phase - phase0, math.pi)) < 0.2


def test_least_squares_with_nuisance_blocks_matches_ordinary_least_squares() -> None:
    """A linear model: 2 global parameters, 2 nuisance per window. The Schur-complement
    solution and its white covariance equal the dense OLS ones."""
    rng = np.random.default_rng(5)
    windows, rows = 6, 40
    a = [rng.normal(size=(rows, 2)) for _ in range(windows)]
    b = [rng.normal(size=(rows, 2)) for _ in range(windows)]
    truth = np.array([1.5, -0.7])
    nuisance = rng.normal(size=(windows, 2))
    y = [a[k] @ truth + b[k] @ nuisance[k] + rng.normal(0, 0.1, rows) for k in range(windows)]

    def evaluate(x, states):
        return [a[k] @ x + b[k] @ states[k] - y[k] for k in range(windows)]

    def linearise(x, states, r):
        return Blocks(list(r), a, b, [[(0, rows)] for _ in range(windows)])

    bounds = Bounds(np.full(2, -10.0), np.full(2, 10.0), np.zeros(2, bool))
    # Converged to the exact minimum (the default stops within 0.14 σ of it).
    result = levenberg_marquardt(evaluate, linearise, np.zeros(2), np.zeros((windows, 2)),
                                 bounds, gain_tol=1e-12)
    dense = np.zeros((windows * rows, 2 + 2 * windows))
    for k in range(windows):
        dense[k * rows:(k + 1) * rows, :2] = a[k]
        dense[k * rows:(k + 1) * rows, 2 + 2 * k: 4 + 2 * k] = b[k]
    solution, *_ = np.linalg.lstsq(dense, np.concatenate(y), rcond=None)
    assert np.allclose(result.x, solution[:2], atol=1e-8)
    dof = windows * rows - dense.shape[1]
    residual = np.concatenate(y) - dense @ solution
    ols = (residual @ residual / dof) * np.linalg.inv(dense.T @ dense)[:2, :2]
    cov = covariance(result.blocks, [2], dof)
    assert np.allclose(cov.naive, ols, rtol=1e-6)
    # For white residuals the sandwich agrees with it to sampling accuracy.
    assert np.allclose(np.sqrt(np.diag(cov.matrix)), np.sqrt(np.diag(ols)), rtol=0.35)


def test_relay_terms_move_the_edges() -> None:
    times = np.array([0.0, 0.1, 0.15, 0.30, 0.301])
    levels = np.array([0, 1, 0, 1, 0])
    delay = LIBRARY["relay_turn_on_delay"].term
    moved_t, moved_l = delay.transform(times, levels, np.array([0.004]))
    # Each closing 4 ms late; the 1 ms conduction at 0.300 never happens.
    assert np.allclose(moved_t, [0.0, 0.104, 0.15])
    assert list(moved_l) == [0, 1, 0]
    zero_cross = LIBRARY["relay_zero_cross_on"].term
    moved_t, _ = zero_cross.transform(times[:3], levels[:3], np.array([50.0, 0.3]))
    psi = 2 * np.pi * 50 * moved_t[1] + 0.3
    assert abs(np.sin(psi)) < 1e-9 and 0.1 <= moved_t[1] < 0.11
    late_off = LIBRARY["relay_off_at_current_zero"].term
    moved_t, _ = late_off.transform(times[:3], levels[:3], np.array([0.5, 50.0, 0.3]))
    assert 0.15 <= moved_t[2] < 0.16
    assert abs(np.sin(2 * np.pi * 50 * moved_t[2] + 0.3 - 0.5)) < 1e-9


def _sampled(wave, duration: float, rate: float, jitter: float, seed: int):
    """A 0/1 command read at `rate` with the reading instants scattered by `jitter` [s]."""
    exact, levels = wave.edges(duration)
    sampled = np.arange(0.0, duration, 1 / rate)
    rng = np.random.default_rng(seed)
    instants = np.clip(sampled + rng.normal(0, jitter, len(sampled)), 0.0, duration)
    read = levels[np.searchsorted(exact, instants, side="right") - 1]
    return exact, levels, sampled, read


def test_sampled_edges_snap_to_the_generator_lattice() -> None:
    exact, levels, sampled, read = _sampled(square(3.0, points_per_period=20), 20.0, 370.0,
                                            1e-4, seed=2)
    midpoints, _ = switching_edges(sampled, read)
    snapped, snapped_levels, how, timing = lattice_edges(sampled, read)
    assert "snapped" in how and timing is not None
    assert np.array_equal(snapped_levels, levels[: len(snapped_levels)])
    midpoint_error = np.max(np.abs(midpoints[1:] - exact[1:]))
    assert midpoint_error > 1e-3  # up to half a sample, 1.35 ms
    assert np.max(np.abs(snapped[1:] - exact[1:])) < midpoint_error / 4


def test_the_lattice_uncertainty_is_what_its_error_is() -> None:
    """Random intervals on a 137 points/s lattice read at 1 kHz with 0.1 ms jitter: the
    edges come out to tens of µs (a mains period is 20 ms), and the reported standard
    error of the lattice's origin matches the error it makes over many sessions."""
    from rig.waveforms import random_intervals

    wave = random_intervals(0.05, 0.08, 1100, 137.0, seed=51)
    z, errors = [], []
    for seed in range(30):
        exact, _, sampled, read = _sampled(wave, 8.0, 1000.0, 1e-4, seed)
        snapped, _, _, timing = lattice_edges(sampled, read, 137.0)
        assert timing is not None and len(snapped) == len(exact)
        errors.append(np.max(np.abs(snapped[1:] - exact[1:])))
        z.append((snapped[1] - exact[1]) / np.sqrt(timing.covariance[0, 0]))
    assert np.median(errors) < 6e-5
    assert 0.6 < np.sqrt(np.mean(np.square(z))) < 1.5


def test_the_model_built_through_the_term_interface_predicts_like_the_superset() -> None:
    truth = LIBRARY["drag_theta"].apply(free_decay_truth(config_with()),
                                        {"coefficient": 3e-7})
    data = record(truth, None, 12.0, Instruments(displacement=False),
                  initial=free_decay_initial(truth), seed=41)
    result = identify([("decay", data)], "free-decay", config_with(friction=FREE_DECAY_START))
    added = [e.effect.name for e in result.after.effects]
    assert added, "an effect should have been added"
    built = final_model(result.study, result.after)
    assert [t.name for t in built.terms][-len(added):] == added
    assert all(t.name in {x.name for x in built.terms} for t in result.study.setup.model.terms)
    superset = result.after.fit.point
    ev = result.study.evaluator
    which = result.study.fit_windows
    expected = ev.residuals(superset, which)
    actual = ev.residuals(Point(built, superset.offsets, superset.states), which)
    assert expected is not None and actual is not None
    assert max(float(np.max(np.abs(e - a))) for e, a in zip(expected, actual,
                                                             strict=True)) < 1e-6


@pytest.mark.parametrize(("value", "stderr", "shown"), [
    (49.9620872111266, 5.6e-05, "49.962087"),  # a mains frequency: its digits matter
    (0.0003039532941999756, 1.764e-08, "0.000303953"),
    (0.004539, 1.31e-05, "0.004539"),  # never fewer than four significant digits
    (4.955e-08, 5.343e-08, "4.955e-08"),
    (1.5, float("nan"), "1.5"),
])
def test_a_fitted_value_is_shown_to_the_digits_its_error_supports(value, stderr, shown) -> None:
    from rig.identify.report import _fmt_estimate

    assert _fmt_estimate(value, stderr) == shown


def test_a_strength_s_distance_from_its_null_in_standard_errors() -> None:
    """One parameter: |value − null| / stderr (the issue's on-state drop refit at 0.105 ±
    0.30 V is 0.35 σ from zero: not an effect found). Two: the Wald distance with their
    correlation, as the normal deviate of the same χ² tail."""
    one = strength_sigmas(np.array([0.105]), np.array([0.30]), np.array([[0.01]]))
    assert one == pytest.approx(0.35)
    assert strength_sigmas(np.array([-3.0]), np.array([1.0]), np.array([[4.0]])) == 3.0
    # Two independent parameters each 2σ out: χ² = 8 on 2 dof, p = e^-4 = 0.0183 → 2.36σ.
    independent = strength_sigmas(np.array([2.0, 2.0]), np.ones(2), np.eye(2))
    assert independent == pytest.approx(2.3592, abs=1e-3)
    # Strongly correlated parameters moved together along their correlation: hardly
    # distinguishable; moved against it: far out.
    correlated = np.array([[1.0, 0.95], [0.95, 1.0]])
    along = strength_sigmas(np.array([2.0, 2.0]), np.ones(2), correlated)
    against = strength_sigmas(np.array([2.0, -2.0]), np.ones(2), correlated)
    assert along < 2.0 < against
    # The covariance is rescaled to the reported stderr (its correlations kept).
    assert strength_sigmas(np.array([2.0, 2.0]), np.ones(2), 9.0 * np.eye(2)) == \
        pytest.approx(independent)
    assert strength_sigmas(np.array([]), np.array([]), np.zeros((0, 0))) == math.inf
    assert strength_sigmas(np.array([1.0]), np.array([np.nan]), np.array([[1.0]])) == 0.0
