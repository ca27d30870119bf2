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
    session_model,
    session_phase,
)

DURATION = 8.0
VOLTS = (5.0, 7.0)


def heldout_noise(truth, sessions, result, mains_hz=None) -> float:
    """What the instruments add to the displacement on the held-out windows (the larger of
    the sessions'): the residual a perfect model leaves there."""
    return max(noise_rms(session_model(truth, k, v, mains_hz[k] if mains_hz else None), data,
                         "displacement", DURATION, switching=wave, flick=5.0,
                         within=result.heldout_intervals())
               for k, (v, (_, data, wave)) in enumerate(zip(VOLTS, sessions, strict=True)))


def session_phases(result, sessions, truth) -> dict[str, float]:
    """Each session's true mains phase, as the copy (modulo π) nearest its fitted value."""
    return {f"supply.phase[{name}]": nearest_alias(
        result.parameter(f"supply.phase[{name}]")["value"], session_phase(truth, k), math.pi)
        for k, (name, _, _) in enumerate(sessions)}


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
    noise = heldout_noise(truth, sessions, result)
    assert_heldout_explained(result.document, "displacement_rms_m", noise)
    # Each session's own mains phase too (they differ by 2.3 rad).
    phases = session_phases(result, sessions, truth)
    assert_within(result.document, {"solenoid.a": DRIVEN_TRUTH["solenoid.a"], **phases,
                           **{f"{LIBRARY[effect].term.name}.{k}": v
                              for k, v in values.items()}})


def test_each_session_s_own_mains_frequency_is_found_and_nothing_added(tmp_path) -> None:
    """A control on a real grid: nothing undeclared, but the mains ran off nominal and not
    the same in the two sessions (the fit is told 50 Hz). The frequencies are found, nothing
    is added, and the error is the instruments' noise; held at 50 Hz, the fit stays more
    than ten times that off (the phase drifts by radians over a session)."""
    truth, mains = driven_truth(), (49.93, 50.06)
    sessions = driven_sessions(truth, VOLTS, DURATION, tmp_path, seed=73, mains_hz=mains)
    named = [(name, data) for name, data, _ in sessions]
    settings = IdentifySettings(holdout="interleaved")
    result = outcome(identify(named, "driven", driven_start(), settings))
    assert result.added == []
    noise = heldout_noise(truth, sessions, result, mains)
    after = result.error("after", "heldout", "displacement_rms_m")
    assert 0.9 * noise < after < 1.1 * noise, f"after {after:.4g} vs noise {noise:.4g}"
    # The same fit with the frequency held at its nominal 50 Hz (the base model only).
    nominal = outcome(identify(named, "driven", driven_start(),
                               IdentifySettings(holdout="interleaved", max_effects=0),
                               fixed=("supply.frequency",)))
    assert nominal.error("before", "heldout", "displacement_rms_m") > 10 * noise
    assert_within(result.document, {
        "solenoid.a": DRIVEN_TRUTH["solenoid.a"],
        **{f"supply.frequency[{name}]": hz
           for (name, _, _), hz in zip(sessions, mains, strict=True)},
        **session_phases(result, sessions, truth)})
