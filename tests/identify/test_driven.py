"""Driven sessions (the coupled rig under random relay switching, two supply voltages): the
solenoid's and the circuit's effects the fit is not told about are found.

Why two voltages: the motion sees the solenoid through the pull averaged over each relay
closing. One voltage gives one pull per closing length, which the force scale (solenoid.a)
and the mains phase absorb whatever the circuit did; effects that grow differently with the
voltage than the pull's V² (an on-state drop, saturation) are told apart only across
voltages (the thesis drove at 14, 18 and 22 V)."""

from __future__ import annotations

import math

import pytest

from rig.identify import LIBRARY, IdentifySettings, identify
from tests.identify.sessions import (
    DRIVEN_TRUTH,
    assert_heldout_explained,
    assert_within,
    driven_sessions,
    driven_start,
    driven_truth,
    nearest_alias,
    noise_rms,
    outcome,
    session_phase,
)

DURATION = 8.0
VOLTS = (5.0, 7.0)


@pytest.mark.parametrize(("effect", "values", "category"), [
    ("ssr_voltage_drop", {"voltage": 1.1}, "circuit"),
    ("magnetic_saturation", {"saturation": 0.0045}, "solenoid"),
    ("relay_turn_on_delay", {"delay": 0.0017}, "relay"),
])
def test_driven_effect_is_found(tmp_path, effect: str, values: dict[str, float],
                                category: str) -> None:
    truth = LIBRARY[effect].apply(driven_truth(), values)
    sessions = driven_sessions(truth, VOLTS, DURATION, tmp_path, seed=51)
    settings = IdentifySettings(holdout="interleaved")
    result = outcome(identify([(name, data) for name, data, _ in sessions], "driven",
                              driven_start(), settings))
    assert result.added == [effect]
    assert result.document["effects_added"][0]["category"] == category
    heldout = result.heldout_intervals()
    noise = max(noise_rms(truth.with_values({"supply.voltage": v,
                                             "supply.phase": session_phase(truth, k)}),
                          data, "displacement", DURATION, switching=wave, flick=5.0,
                          within=heldout)
                for k, (v, (_, data, wave)) in enumerate(zip(VOLTS, sessions, strict=True)))
    assert_heldout_explained(result.document, "displacement_rms_m", noise)
    # Each session's own mains phase too (they differ by 2.3 rad).
    phases = {f"supply.phase[{name}]": nearest_alias(
        result.parameter(f"supply.phase[{name}]")["value"], session_phase(truth, k), math.pi)
        for k, (name, _, _) in enumerate(sessions)}
    assert_within(result.document, {"solenoid.a": DRIVEN_TRUTH["solenoid.a"], **phases,
                           **{f"{LIBRARY[effect].term.name}.{k}": v
                              for k, v in values.items()}})
