"""Rosenstein's estimate on systems whose largest exponent is known."""

from __future__ import annotations

import numpy as np
import pytest

from rig.analysis.lyapunov import angle_lyapunov, largest_lyapunov
from tests.analysis.lorenz import LORENZ_EXPONENT, lorenz_x

TRAJECTORIES = 8


def test_logistic_map_gives_ln2() -> None:
    x = np.empty(3100)
    x[0] = 0.1234
    for i in range(1, x.size):
        x[i] = 4.0 * x[i - 1] * (1.0 - x[i - 1])
    estimate = largest_lyapunov(x[100:], dt=1.0, dimension=2, delay=1, theiler=5, horizon=20)
    assert estimate.exponent == pytest.approx(np.log(2), rel=0.03)
    assert estimate.uncertainty is not None and 0 < estimate.uncertainty < 0.05
    assert abs(estimate.exponent - np.log(2)) < 3 * estimate.uncertainty + 0.01


def test_lorenz_x_component_over_several_trajectories() -> None:
    """One chaotic trajectory is a single draw: its last bits differ between machines, and
    over 60 trajectories of 150 s the estimate scatters by 0.04-0.06 with a tail down to
    0.72 (`python -m benchmarks.lyapunov`: mean 0.875, 3.5 % under Sprott's value, the
    known bias of Rosenstein's slope on a record this short). So the check is on a sample:
    its median within 10 %, and the reported uncertainties as large as the estimates' actual
    errors (the median error under two reported uncertainties; there 0.7), without being
    so wide that they cover anything."""
    dt = 0.01
    estimates = [
        largest_lyapunov(x, dt=dt, dimension=5, delay=15, theiler=100, horizon=1200)
        for x in lorenz_x(TRAJECTORIES, 150.0, dt, seed=3)
    ]
    exponents = np.array([e.exponent for e in estimates])
    uncertainties = np.array([e.uncertainty for e in estimates])
    assert np.median(exponents) == pytest.approx(LORENZ_EXPONENT, rel=0.10), exponents
    assert np.median(uncertainties) < 0.1 * LORENZ_EXPONENT, uncertainties
    errors_in_uncertainties = np.abs(exponents - LORENZ_EXPONENT) / uncertainties
    assert np.median(errors_in_uncertainties) < 2.0, errors_in_uncertainties
    for estimate in estimates:
        assert estimate.region is not None and 0 < estimate.region[0] < estimate.region[1]
        # The region is in time units: the curve's own steps, not its indices.
        curve = estimate.curve
        assert curve is not None and estimate.region[1] <= curve.steps[-1] * dt


def test_periodic_signal_has_no_linear_region() -> None:
    t = np.arange(0.0, 60.0, 1e-3)
    estimate = angle_lyapunov(t, 0.8 * np.sin(2 * np.pi * 4.0 * t), period=0.25)
    assert estimate.exponent is None
    assert "no linear region" in estimate.note


def test_noise_is_not_called_chaos() -> None:
    """White noise decorrelates at once: the separation jumps to its plateau in one step,
    with no stretch of exponential growth to fit."""
    rng = np.random.default_rng(0)
    estimate = largest_lyapunov(
        rng.normal(size=4000), dt=1.0, dimension=3, delay=1, theiler=5, horizon=30
    )
    assert estimate.exponent is None
