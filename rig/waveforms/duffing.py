"""The thesis's chaotic switching profile (3.3, eq. 3.1): the forced double-well Duffing
oscillator

    ẍ + α ẋ + β x + γ x³ = A sin(ω τ),   α = 0.168, β = −0.5, γ = 0.5, A = 0.177,

integrated from x = 1, ẋ = 0 (table A.5) with scipy and sampled at equal steps of the
dimensionless time τ, one sample per point; a point is on where x > 0 and off where x ≤ 0
(the thesis: "x ≤ 0 … rounded off to 0 … x > 0 … to 1").

The forcing frequency is the one parameter the thesis does not settle: the text says
ω = 100π, the code (table A.5) uses 2000·2π, and with either the response stays in the
right-hand well next to x = 1, so every point is on and there is no switching at all (see the
tests). We default to ω = 0.7, inside the band 0.64 ≲ ω ≲ 0.86 where these α, β, γ, A give
sustained cross-well chaos from x = 1, ẋ = 0 (measured: trajectories 1e-8 apart separate to
order 1; about 0.7 well changes per forcing period), with a periodic window near ω = 0.75;
at 0.88–0.92 the motion is periodic, and ω = 1 gives a chaotic transient that settles on a
periodic orbit. The thesis's code writes out the velocity (`G = x(:,2)*1000*1000`, its
thresholding loop commented out) while its text thresholds the displacement; displacement is
the default and `variable="velocity"` gives the other.

Chaos means the samples are reproducible for a given scipy build only up to the Lyapunov
horizon (about 80–90 points at the defaults); beyond it a different integrator, tolerance or
library version gives a different but equally valid chaotic sequence. Record the points.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from rig.waveforms.waveform import SwitchingWaveform, WaveformError

THESIS_ALPHA = 0.168
THESIS_BETA = -0.5
THESIS_GAMMA = 0.5
THESIS_AMPLITUDE = 0.177
THESIS_OMEGA = 100 * math.pi  # as the thesis text states it; gives no switching (see above)
DEFAULT_OMEGA = 0.7
DEFAULT_POINTS_PER_FORCING_PERIOD = 4.0
# Tolerances well below what the Lyapunov horizon can resolve; tighter only costs time.
_RTOL = 1e-11
_ATOL = 1e-12

DuffingVariable = Literal["displacement", "velocity"]


def duffing_samples(
    n_points: int,
    alpha: float = THESIS_ALPHA,
    beta: float = THESIS_BETA,
    gamma: float = THESIS_GAMMA,
    amplitude: float = THESIS_AMPLITUDE,
    omega: float = DEFAULT_OMEGA,
    x0: float = 1.0,
    v0: float = 0.0,
    points_per_forcing_period: float = DEFAULT_POINTS_PER_FORCING_PERIOD,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Duffing solution at τ_k = k·2π/(ω·points_per_forcing_period), k = 0 … n−1:
    returns (τ, x, ẋ)."""
    if n_points < 1:
        raise WaveformError(f"the chaotic profile needs at least 1 point, got {n_points}")
    if not (math.isfinite(omega) and omega > 0):
        raise WaveformError(f"Duffing forcing frequency ω must be > 0 [rad per τ], got {omega}")
    if not (math.isfinite(points_per_forcing_period) and points_per_forcing_period > 0):
        raise WaveformError(
            f"points per forcing period must be > 0, got {points_per_forcing_period}"
        )
    step = 2 * math.pi / (omega * points_per_forcing_period)
    tau = np.arange(n_points) * step

    def rhs(t: float, state: np.ndarray) -> tuple[float, float]:
        # Python floats: an escaping solution turns inf without numpy's overflow warnings
        # (the error below says what happened).
        x, v = float(state[0]), float(state[1])
        return v, amplitude * math.sin(omega * t) - alpha * v - beta * x - gamma * x * x * x

    if n_points == 1:
        return tau, np.array([x0], float), np.array([v0], float)
    from scipy.integrate import odeint  # here, not at the top: keeps `rig --help` fast

    solution, info = odeint(
        rhs,
        [x0, v0],
        tau,
        tfirst=True,
        rtol=_RTOL,
        atol=_ATOL,
        mxstep=1_000_000,
        full_output=True,
    )
    if info["message"] != "Integration successful." or not np.all(np.isfinite(solution)):
        raise WaveformError(
            f"the Duffing integration failed ({info['message']}); with γ < 0 or large A the "
            "solution can escape to infinity"
        )
    return tau, solution[:, 0], solution[:, 1]


def chaotic(
    n_points: int = 1240,
    point_rate: float = 24.0,
    alpha: float = THESIS_ALPHA,
    beta: float = THESIS_BETA,
    gamma: float = THESIS_GAMMA,
    amplitude: float = THESIS_AMPLITUDE,
    omega: float = DEFAULT_OMEGA,
    x0: float = 1.0,
    v0: float = 0.0,
    points_per_forcing_period: float = DEFAULT_POINTS_PER_FORCING_PERIOD,
    variable: DuffingVariable = "displacement",
) -> SwitchingWaveform:
    """The chaotic profile: on where the Duffing `variable` is > 0, off where it is ≤ 0."""
    if variable not in ("displacement", "velocity"):
        raise WaveformError(f"variable must be 'displacement' or 'velocity', got {variable!r}")
    _, x, v = duffing_samples(
        n_points, alpha, beta, gamma, amplitude, omega, x0, v0, points_per_forcing_period
    )
    signal = x if variable == "displacement" else v
    label = (
        f"chaotic: Duffing α={alpha:g} β={beta:g} γ={gamma:g} A={amplitude:g} ω={omega:g}, "
        f"{variable} > 0, {points_per_forcing_period:g} points per forcing period, "
        f"{n_points} points at {point_rate:g} points/s"
    )
    return SwitchingWaveform((signal > 0).astype(np.uint8), point_rate, label)
