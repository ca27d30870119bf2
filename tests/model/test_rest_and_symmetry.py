"""Invariants: the hanging rest state under pure vertical forcing, and the symmetric pair
reducing to the single parametric pendulum of thesis eq. 2.1."""

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from rig.model import DynamicsTerm, Parameter, RigModel, Tolerances, simulate, term_function

from .conftest import four_hz


def test_hanging_rest_state_stays_at_rest_under_vertical_forcing(
    lossless_model: RigModel,
) -> None:
    model = lossless_model.with_voltage(22.0).with_values({"stop.stiffness": 2e5})
    result = simulate(
        model, four_hz(), 10.0, sample_rate=500, tolerances=Tolerances(rtol=1e-10, atol=1e-12)
    )
    assert np.ptp(result.y) > 0.002, "the support must really be driven"
    assert np.max(np.abs(result.theta - model.hanging_angle)) < 1e-9
    assert np.max(np.abs(result.thetadot)) < 1e-8


@term_function
def _shaker(t, x, relay, p, out):
    out[0] += p[0] * math.sin(2.0 * math.pi * p[1] * t)


SHAKER = DynamicsTerm(
    "shaker",
    "generic",
    (Parameter("force", "N", 0.0, 0.0, 1e4), Parameter("frequency", "Hz", 1.0, 0.0, 100.0)),
    "a smooth sinusoidal force on the support",
    function=_shaker,
)


def test_symmetric_pair_reduces_to_eq_2_1(lossless_model: RigModel) -> None:
    symmetric = lossless_model.with_values(
        {
            "pendulums.subtended_angle": 0.0,
            "pendulums.m2": lossless_model.values["pendulums.m1"],
            "pendulums.l2": lossless_model.values["pendulums.l1"],
            "pendulums.j2": lossless_model.values["pendulums.j1"],
            "viscous_theta.c": 2e-6,
        }
    ).with_term(SHAKER, {"force": 25.0, "frequency": 3.7})
    assert abs(symmetric.hanging_angle) < 1e-15
    start = symmetric.rest_state()
    start[2] = 0.3
    duration = 2.0
    result = simulate(
        symmetric,
        None,
        duration,
        sample_rate=5000,
        initial=start,
        tolerances=Tolerances(rtol=1e-11, atol=1e-12, max_step=5e-4),
    )
    v = symmetric.values
    ml = 2 * v["pendulums.m1"] * v["pendulums.l1"]
    sum_j = 2 * v["pendulums.j1"] + 2 * v["pendulums.m1"] * v["pendulums.l1"] ** 2
    omega0 = math.sqrt(ml * v["gravity.g"] / sum_j)
    gamma = v["viscous_theta.c"] / (sum_j * omega0)
    # Eq. 2.1 with the simulated support acceleration as its forcing: p cos(ωτ) = ÿ/g.
    support_accel = CubicSpline(result.t, result.ydot).derivative()

    def eq_2_1(tau: float, s: np.ndarray) -> list[float]:
        forcing = support_accel(tau / omega0) / v["gravity.g"]
        return [s[1], -gamma * s[1] - (1 + forcing) * math.sin(s[0])]

    tau = result.t * omega0
    single = solve_ivp(
        eq_2_1, (0, tau[-1]), [0.3, 0.0], t_eval=tau, method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert np.ptp(result.y) > 1e-3
    assert np.max(np.abs(single.y[0] - result.theta)) < 1e-5


def test_samples_never_go_past_the_duration(thesis_model: RigModel) -> None:
    """A duration off the sample grid (a prediction of a recorded stretch) ends on the last
    sample inside it, not on one past the end the integrator never reached."""
    result = simulate(thesis_model, four_hz(), 0.10395, sample_rate=1000, flick=5.0)
    assert result.t[-1] == 0.103 and np.isfinite(result.theta).all()
    assert len(simulate(thesis_model, None, 0.1, sample_rate=1000).t) == 101
