"""Sessions with known truth for the identification tests: a model with an effect the
fitting code is not told about, measured as the rig would (10-bit encoder, laser noise,
timing jitter), written to MCAP and read back."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.config.rig import RigConfig
from rig.identify import Identification, IdentifySettings, Instruments, record, report_document
from rig.identify.measured import block_average
from rig.identify.measurement import INSTRUMENT_PRESETS
from rig.model import RigModel, SwitchingInput, simulate
from rig.recording import read_session, write_session
from rig.session_data import SessionData

# Values the tests set explicitly (different from the library's and the config's defaults),
# so nothing depends on defaults the lead may retune.
FREE_DECAY_TRUTH = {"viscous_theta.c": 6e-6, "coulomb.sigma_theta": 1.2e-4}
FREE_DECAY_START = {"c_theta": 1.5e-5, "sigma_theta": 3e-4}  # the config the fit starts from
FREE_VIBRATION_TRUTH = {"spring.stiffness": 268.0, "viscous_y.c": 0.05, "coulomb.sigma_y": 0.02}
FREE_VIBRATION_START = {"c_y": 0.1, "sigma_y": 0.05}
RELEASE_ANGLE = np.radians(135.0)  # thesis 6.2.2
DISPLACEMENT_RATE_HZ = IdentifySettings().displacement_rate_hz
INSTRUMENTS = Instruments(encoder_rate_hz=370.0, counts_per_rev=1024, laser_noise_m=1.5e-6,
                          timing_jitter_s=1e-4)


def config_with(friction: dict[str, float] | None = None, support: dict[str, float] | None
                = None, **sections: dict[str, float]) -> RigConfig:
    """The thesis config with some values replaced (the stop switched off: the tests keep
    the support away from it)."""
    base = RigConfig()
    updates: dict[str, object] = {
        "stop": base.stop.model_copy(update={"stiffness": 1e-3}),
        "friction": base.friction.model_copy(update=friction or {}),
        "support": base.support.model_copy(update=support or {}),
    }
    for name, values in sections.items():
        updates[name] = getattr(base, name).model_copy(update=values)
    return base.model_copy(update=updates)


def free_decay_truth(config: RigConfig) -> RigModel:
    return RigModel.from_config(config).clamped("support").with_values(FREE_DECAY_TRUTH)


def free_vibration_truth(config: RigConfig) -> RigModel:
    return RigModel.from_config(config).without_pendulums().with_values(FREE_VIBRATION_TRUTH)


def free_decay_initial(model: RigModel) -> np.ndarray:
    return np.array([0.0, 0.0, model.hanging_angle + RELEASE_ANGLE, 0.0, 0.0])


def through_mcap(data: SessionData, path: Path) -> Path:
    write_session(path, data)
    return path


def measured(model: RigModel, duration: float, path: Path, seed: int,
             switching: SwitchingInput | None = None, initial: np.ndarray | None = None,
             flick: float = 0.0, instruments: Instruments = INSTRUMENTS) -> SessionData:
    """Simulate, measure, write as a recording and read it back."""
    data = record(model, switching, duration, instruments, initial=initial, flick=flick,
                  seed=seed)
    return read_session(through_mcap(data, path))


def noise_rms(model: RigModel, data: SessionData, signal: str, duration: float,
              switching: SwitchingInput | None = None, initial: np.ndarray | None = None,
              flick: float = 0.0, within: list[tuple[float, float]] | None = None) -> float:
    """RMS of what the instruments add (quantisation, noise, jitter) to the true signal at
    the recorded times (those inside the `within` intervals): what a perfect model leaves as
    residual there."""
    stream = data.angle if signal == "angle" else data.displacement
    assert stream is not None
    times = stream.time
    truth = simulate(model, switching, duration, initial=initial, flick=flick,
                     sample_times=times[times <= duration])
    true_values = truth.theta if signal == "angle" else truth.y
    measured_values = stream.angle if signal == "angle" else stream.displacement
    for term in model.sensor_terms:
        true_values = term.measure("theta" if signal == "angle" else "y", truth.t,
                                   true_values, model.term_values(term))
    error = measured_values[: len(true_values)] - true_values
    t = times[: len(true_values)]
    if signal == "displacement":  # the fit sees the laser block-averaged, like this
        size = max(1, round(1.0 / float(np.median(np.diff(t))) / DISPLACEMENT_RATE_HZ))
        t, error = block_average(t, error, size)
    keep = np.isfinite(error)
    if within is not None:
        keep &= np.any([(t >= a) & (t < b) for a, b in within], axis=0)
    return float(np.std(error[keep]))


@dataclass
class Outcome:
    document: dict
    result: Identification

    @property
    def added(self) -> list[str]:
        return [e["name"] for e in self.document["effects_added"]]

    def parameter(self, name: str) -> dict:
        return self.document["parameters"][name]

    def error(self, when: str, split: str, key: str) -> float:
        return self.document[f"error_{when}"][split][key]

    def heldout_intervals(self) -> list[tuple[float, float]]:
        study = self.result.study
        return [(study.windows[w].t0, study.windows[w].t1) for w in study.heldout_windows]


def outcome(result: Identification) -> Outcome:
    return Outcome(report_document(result), result)


def assert_within(document: dict, truth: dict[str, float], sigmas: float = 3.0) -> None:
    """Every named fitted value of a report (`report.json`) lies within `sigmas` of its
    reported standard error of the truth."""
    failures = []
    for name, true_value in truth.items():
        entry = document["parameters"][name]
        deviation = abs(entry["value"] - true_value) / entry["stderr"]
        if not deviation <= sigmas:
            failures.append(f"{name}: {entry['value']:.6g} ± {entry['stderr']:.3g}, truth "
                            f"{true_value:.6g} ({deviation:.1f} σ)")
    assert not failures, "; ".join(failures)


def nearest_alias(value: float, truth: float, period: float) -> float:
    """The copy of `truth` (modulo `period`) nearest `value`: the motion sees the mains phase
    only modulo π (the pull goes with i², the same for V and −V)."""
    return truth + period * round((value - truth) / period)


def assert_explained(before: float, after: float, noise: float) -> None:
    """The error after the loop is the instruments' noise, and the drop from before is what
    the effect explains: before² − after² ≈ before² − noise² (the effect's own share)."""
    assert before > 1.05 * noise, f"the effect was not visible: {before:.4g} vs {noise:.4g}"
    assert 0.9 * noise < after < 1.1 * noise, f"after {after:.4g} vs noise {noise:.4g}"
    assert before**2 - after**2 >= 0.8 * (before**2 - noise**2)


def assert_heldout_explained(document: dict, key: str, noise: float) -> None:
    """`assert_explained` on a report's held-out figure `key` (e.g. `angle_rms_rad`)."""
    assert_explained(document["error_before"]["heldout"][key],
                     document["error_after"]["heldout"][key], noise)


# Driven sessions: explicit solenoid and circuit values (truth and the config the fit starts
# from), the stop out of reach, random relay intervals on a point lattice that is not a
# multiple of the mains (so the closings meet every mains phase).
DRIVEN_TRUTH = {"solenoid.a": 3.3e-4, "solenoid.b": 0.037, "solenoid.gap_at_rest": 0.034,
                "circuit.resistance": 0.6, "supply.phase": 0.7}
DRIVEN_START = {"solenoid": {"a": 2.8e-4, "b": 0.037, "gap_at_rest": 0.034},
                "circuit": {"resistance": 0.6}}
POINT_RATE = 137.0
# The rig's own firmware (rigenc-v1) stamps each read with micros() as it samples: its stamps
# scatter by microseconds, not the legacy sketch's 0.1 ms. That matters here: the edges are
# found from the sampled switching signal, and a closing misplaced by 0.1 ms moves the mains
# phase of its current pulse enough to leave microns of displacement residual.
DRIVEN_INSTRUMENTS = INSTRUMENT_PRESETS["rigenc"]


def driven_truth() -> RigModel:
    return RigModel.from_config(config_with()).with_values(DRIVEN_TRUTH)


def driven_start() -> RigConfig:
    return config_with(**DRIVEN_START)


def switching(duration: float, seed: int):
    from rig.waveforms import random_intervals

    return random_intervals(0.05, 0.08, round(duration * POINT_RATE), POINT_RATE, seed=seed)


def session_phase(model: RigModel, k: int) -> float:
    """The mains phase at the t = 0 of driven session k: each starts elsewhere in the mains
    cycle, as recordings do."""
    return float(np.angle(np.exp(1j * (model.values["supply.phase"] + 2.3 * k))))


def session_model(model: RigModel, k: int, volts: float, mains_hz: float | None = None
                  ) -> RigModel:
    """The model as driven session k ran: its supply voltage, its own mains phase
    (`session_phase`) and, if given, its mains frequency."""
    values = {"supply.voltage": volts, "supply.phase": session_phase(model, k)}
    if mains_hz is not None:
        values["supply.frequency"] = mains_hz
    return model.with_values(values)


def driven_sessions(model: RigModel, volts: tuple[float, ...], duration: float,
                    directory: Path, seed: int, mains_hz: tuple[float, ...] | None = None
                    ) -> list[tuple[str, SessionData, object]]:
    """One recorded session per supply voltage, each as `session_model` runs it (the
    voltage and the point rate in the session metadata, as a recording would carry them;
    the mains frequency, as on a real rig, nowhere)."""
    out = []
    for k, volts_k in enumerate(volts):
        wave = switching(duration, seed + k)
        data = record(session_model(model, k, volts_k, mains_hz[k] if mains_hz else None),
                      wave, duration, DRIVEN_INSTRUMENTS, flick=5.0, seed=seed + k)
        data.metadata["supply_voltage_v"] = repr(volts_k)
        data.metadata["waveform_point_rate_hz"] = repr(POINT_RATE)
        path = through_mcap(data, directory / f"driven_{volts_k:g}V.mcap")
        out.append((path.stem, read_session(path), wave))
    return out
