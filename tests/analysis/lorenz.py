"""Lorenz trajectories (σ = 10, ρ = 28, β = 8/3) whose largest Lyapunov exponent is known,
many at once: the estimator is checked over a sample of trajectories, never on one, because
a chaotic trajectory's last bits differ from machine to machine (SIMD paths, libm)."""

from __future__ import annotations

import numpy as np

LORENZ_EXPONENT = 0.9056  # Sprott, "Chaos and Time-Series Analysis" (2003), table A.1


def _rate(state: np.ndarray) -> np.ndarray:
    x, y, z = state
    return np.array([10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z])


def lorenz_x(
    trajectories: int, duration: float, dt: float, seed: int, transient: float = 20.0,
    substeps: int = 2,
) -> np.ndarray:
    """x(t) sampled every `dt` for `duration` after a `transient`, one row per trajectory,
    from starts scattered around (1, 1, 1). Classic RK4 at dt/substeps, all trajectories in
    one array: accurate to far below what the estimator resolves, and chaos makes any two
    integrators part after a few Lyapunov times anyway."""
    rng = np.random.default_rng(seed)
    state = (1.0 + rng.normal(size=(trajectories, 3))).T
    h = dt / substeps
    skip = round(transient / dt)
    samples = skip + round(duration / dt)
    x = np.empty((trajectories, samples))
    for i in range(samples):
        x[:, i] = state[0]
        for _ in range(substeps):
            k1 = _rate(state)
            k2 = _rate(state + 0.5 * h * k1)
            k3 = _rate(state + 0.5 * h * k2)
            k4 = _rate(state + h * k3)
            state = state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x[:, skip:]
