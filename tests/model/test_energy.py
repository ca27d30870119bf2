"""With every loss and input off the mechanical energy is conserved (docs/model.md's first test)."""

import numpy as np
import pytest

from rig.model import RigModel, Tolerances, simulate

TIGHT = Tolerances(rtol=1e-12, atol=1e-13, max_step=2e-3)


@pytest.mark.parametrize(
    ("label", "y0", "theta_offset", "theta_dot0"),
    [("swinging", 0.004, 2.0, 0.0), ("rotating", -0.003, 0.0, 40.0)],
)
def test_energy_drift_below_1e_8_over_10_s(
    lossless_model: RigModel, label: str, y0: float, theta_offset: float, theta_dot0: float
) -> None:
    start = lossless_model.rest_state()
    start[0], start[2], start[3] = y0, start[2] + theta_offset, theta_dot0
    result = simulate(lossless_model, None, 10.0, sample_rate=200, initial=start, tolerances=TIGHT)
    energy = lossless_model.mechanical_energy(result.states())
    floor = lossless_model.mechanical_energy(lossless_model.rest_state())
    drift = np.max(np.abs(energy - energy[0])) / (energy[0] - floor)
    assert drift < 1e-8, f"{label}: relative energy drift {drift:.2e}"
    # The motion is real: the pendulum swings or turns and the support oscillates.
    assert np.ptp(result.theta) > 1.0 and np.ptp(result.y) > 0.005


def test_energy_is_not_conserved_with_damping(thesis_model: RigModel) -> None:
    """The check above can fail: with the thesis damping on, energy falls."""
    start = thesis_model.rest_state()
    start[2] += 2.0
    result = simulate(thesis_model, None, 3.0, sample_rate=100, initial=start)
    energy = thesis_model.mechanical_energy(result.states())
    assert energy[-1] < energy[0] - 1e-3 * (energy[0] - energy.min())
