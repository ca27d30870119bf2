"""Pendulum free decay (support clamped, thesis 6.2.2): effects the fit is not told about
are found, and a session without one gets none."""

from __future__ import annotations

import math

from rig.identify import LIBRARY, IdentifySettings, identify
from rig.model import DynamicsTerm, Parameter, term_function
from rig.model.standard_terms import QTHETA, THETA, THETADOT
from tests.identify.sessions import (
    FREE_DECAY_START,
    FREE_DECAY_TRUTH,
    assert_heldout_explained,
    assert_within,
    config_with,
    free_decay_initial,
    free_decay_truth,
    measured,
    noise_rms,
    outcome,
)

DURATION = 20.0


@term_function
def _bearing_load_friction(t, x, relay, p, out):
    # Not in the library: friction torque that grows with the bearing load, which the
    # pendulum's weight makes vary with its angle.
    out[QTHETA] -= p[0] * x[THETADOT] * math.cos(x[THETA])


def test_encoder_eccentricity_is_found(tmp_path) -> None:
    truth = LIBRARY["encoder_eccentricity"].apply(free_decay_truth(config_with()),
                                                  {"sine": 0.004, "cosine": -0.006})
    initial = free_decay_initial(truth)
    data = measured(truth, DURATION, tmp_path / "decay.mcap", seed=11, initial=initial)
    result = outcome(identify([("decay", data)], "free-decay",
                              config_with(friction=FREE_DECAY_START)))
    assert result.added == ["encoder_eccentricity"]
    assert result.document["effects_added"][0]["category"] == "sensor"
    noise = noise_rms(truth, data, "angle", DURATION, initial=initial,
                      within=result.heldout_intervals())
    assert_heldout_explained(result.document, "angle_rms_rad", noise)
    assert_within(result.document, {**FREE_DECAY_TRUTH, "encoder_eccentricity.sine": 0.004,
                           "encoder_eccentricity.cosine": -0.006})


def test_no_effect_is_added_to_a_clean_decay(tmp_path) -> None:
    truth = free_decay_truth(config_with())
    initial = free_decay_initial(truth)
    data = measured(truth, DURATION, tmp_path / "decay.mcap", seed=12, initial=initial)
    result = outcome(identify([("decay", data)], "free-decay",
                              config_with(friction=FREE_DECAY_START)))
    assert result.added == []
    assert result.document["unexplained"] == []
    noise = noise_rms(truth, data, "angle", DURATION, initial=initial,
                      within=result.heldout_intervals())
    after = result.error("after", "heldout", "angle_rms_rad")
    assert 0.9 * noise < after < 1.1 * noise
    assert after == result.error("before", "heldout", "angle_rms_rad")
    assert_within(result.document, FREE_DECAY_TRUTH)


BEARING_LOAD = DynamicsTerm(
    "bearing_load_friction", "friction",
    (Parameter("coefficient", "N m s/rad", 0.0, 0.0, 1.0, "viscous torque per cos θ"),),
    "viscous bearing friction proportional to the load: Qθ −= b θ̇ cos θ",
    function=_bearing_load_friction,
)


def test_an_unlisted_effect_is_found_in_form_by_the_generic_dictionary(tmp_path) -> None:
    truth = free_decay_truth(config_with()).with_term(BEARING_LOAD, {"coefficient": 1.1e-5})
    initial = free_decay_initial(truth)
    data = measured(truth, DURATION, tmp_path / "decay.mcap", seed=13, initial=initial)
    result = outcome(identify([("decay", data)], "free-decay",
                              config_with(friction=FREE_DECAY_START)))
    assert result.added == ["generic_qtheta"]
    found = result.document["effects_added"][0]
    assert found["category"] == "generic"
    # The form: a torque −b θ̇ cos θ is the dictionary's feature θ̇ cos θ with weight −b.
    assert list(found["parameters"]) == ["generic_qtheta.thetadot_cos_theta"]
    assert "θ̇ cos θ" in found["form"]
    noise = noise_rms(truth, data, "angle", DURATION, initial=initial,
                      within=result.heldout_intervals())
    assert_heldout_explained(result.document, "angle_rms_rad", noise)
    assert_within(result.document,
                  {**FREE_DECAY_TRUTH, "generic_qtheta.thetadot_cos_theta": -1.1e-5})


def test_an_effect_not_told_from_its_null_is_not_kept(tmp_path) -> None:
    """The acceptance rule on strength: the same decay, the same refit of the eccentricity,
    but required to lie further from its null than the fit puts it: not kept, and the
    trial says why, while the held-out and BIC tests alone would have kept it."""
    truth = LIBRARY["encoder_eccentricity"].apply(free_decay_truth(config_with()),
                                                  {"sine": 0.0015, "cosine": -0.002})
    initial = free_decay_initial(truth)
    data = measured(truth, DURATION, tmp_path / "decay.mcap", seed=14, initial=initial)
    start = config_with(friction=FREE_DECAY_START)
    kept = identify([("decay", data)], "free-decay", start)
    (trial,) = [t for t in kept.rounds[0].trials if t.candidate.effect.name
                == "encoder_eccentricity"]
    assert trial.accepted and trial.strength_sigmas > 2.0
    demanding = IdentifySettings(min_strength_sigmas=1.5 * trial.strength_sigmas)
    refused = identify([("decay", data)], "free-decay", start, demanding)
    (again,) = [t for t in refused.rounds[0].trials if t.candidate.effect.name
                == "encoder_eccentricity"]
    assert again.heldout_p < demanding.heldout_alpha and again.delta_bic < 0
    assert not again.accepted
    assert "standard errors of its null" in again.reason
    assert "encoder_eccentricity" not in [e.effect.name for e in refused.after.effects]
