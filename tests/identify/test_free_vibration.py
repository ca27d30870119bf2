"""Support free vibration (pendulums removed, thesis 6.2.2): a spring law and a stop the fit
is not told about are found."""

from __future__ import annotations

import numpy as np
import pytest

from rig.identify import LIBRARY, identify
from tests.identify.sessions import (
    FREE_VIBRATION_START,
    FREE_VIBRATION_TRUTH,
    assert_heldout_explained,
    assert_within,
    config_with,
    free_vibration_truth,
    measured,
    noise_rms,
    outcome,
)

DURATION = 15.0
RELEASE = np.array([0.006, 0.0, 0.0, 0.0, 0.0])  # from high up, at rest


@pytest.mark.parametrize(("effect", "values", "category"), [
    ("spring_cubic", {"stiffness": 8e5}, "spring"),
    ("lower_stop", {"position": -3.5e-3, "stiffness": 2500.0}, "stop"),
])
def test_support_effect_is_found(tmp_path, effect: str, values: dict[str, float],
                                 category: str) -> None:
    truth = LIBRARY[effect].apply(free_vibration_truth(config_with()), values)
    data = measured(truth, DURATION, tmp_path / "vibration.mcap", seed=31, initial=RELEASE)
    result = outcome(identify([("vibration", data)], "free-vibration",
                              config_with(support={"stiffness": 290.0},
                                          friction=FREE_VIBRATION_START)))
    assert result.added == [effect]
    assert result.document["effects_added"][0]["category"] == category
    noise = noise_rms(truth, data, "displacement", DURATION, initial=RELEASE,
                      within=result.heldout_intervals())
    assert_heldout_explained(result.document, "displacement_rms_m", noise)
    assert_within(result.document, {**FREE_VIBRATION_TRUTH,
                           **{f"{effect}.{k}": v for k, v in values.items()}})
