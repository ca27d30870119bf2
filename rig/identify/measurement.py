"""Realistic measurement of a simulated session: what the rig's instruments would have
recorded. Used to make sessions with known truth (tests, the benchmark, the README example).

- Encoder: sampled at `encoder_rate_hz` with timing jitter (the recorded stamps are the
  nominal times, the true sampling instants scatter about them), the model's sensor terms
  applied, then quantised by the AEAT read-out to `counts_per_rev` from a magnet zero that
  is not the hanging position.
- Laser: sampled at `laser_rate_hz` with jitter, Gaussian noise, digitised to the sensor's
  resolution, measured from a zero that is not the static equilibrium.
- Switching: the commanded level read on the encoder's passes (the Arduino's A3)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rig.model import RigModel, SwitchingInput, simulate
from rig.session_data import AngleStream, DisplacementStream, SessionData, SwitchingStream


@dataclass(frozen=True)
class Instruments:
    encoder_rate_hz: float = 370.0
    counts_per_rev: int = 1024
    magnet_zero_rad: float = 0.9  # encoder reading of the hanging pendulum
    laser_rate_hz: float = 2500.0
    laser_noise_m: float = 1.5e-6
    laser_resolution_m: float = 20e-3 * 1.02 / 16368  # one digit of an ILD1700-20
    laser_zero_m: float = 3e-4  # laser reading at the static equilibrium
    timing_jitter_s: float = 1e-4
    angle: bool = True
    displacement: bool = True


# The rig's two encoder read-outs as `rig simulate --measured` names them: the thesis sketch
# (370 lines/s, stamps scattered by 0.1 ms) and the rigenc-v1 firmware's timing (1 kHz,
# micros() stamped at the read: microseconds), both kept at the sketch's 10 bits.
INSTRUMENT_PRESETS = {
    "legacy": Instruments(),
    "rigenc": Instruments(encoder_rate_hz=1000.0, timing_jitter_s=1e-5),
}


def quantised_angle(theta: np.ndarray, counts_per_rev: int, zero: float) -> tuple[np.ndarray,
                                                                                  np.ndarray]:
    """(counts, unwrapped angle) as the encoder reports `theta` [rad]: the count is the
    floor of the reading, the unwrapped angle counts whole revolutions."""
    position = (theta + zero) / (2 * math.pi) * counts_per_rev
    whole = np.floor(position).astype(np.int64)
    return np.mod(whole, counts_per_rev), whole * (2 * math.pi / counts_per_rev)


def record(
    model: RigModel,
    switching: SwitchingInput | None,
    duration: float,
    instruments: Instruments = Instruments(),
    initial: np.ndarray | None = None,
    flick: float = 0.0,
    seed: int = 0,
) -> SessionData:
    """Simulate `model` and measure it with `instruments`."""
    rng = np.random.default_rng(seed)
    parts, streams = [], {}
    if instruments.angle:
        nominal = np.arange(0.0, duration, 1.0 / instruments.encoder_rate_hz)
        parts.append(("angle", nominal))
    if instruments.displacement:
        nominal = np.arange(0.0, duration, 1.0 / instruments.laser_rate_hz)
        parts.append(("displacement", nominal))
    if not parts:
        raise ValueError("measure at least one signal")
    jittered = {name: np.clip(t + rng.normal(0.0, instruments.timing_jitter_s, len(t)), 0.0,
                              duration) for name, t in parts}
    grid = np.unique(np.concatenate(list(jittered.values())))
    result = simulate(model, switching, duration, initial=initial, flick=flick,
                      sample_times=grid)
    states = {"theta": result.theta, "y": result.y}
    for term in model.sensor_terms:
        for signal in states:
            states[signal] = term.measure(signal, grid, states[signal], model.term_values(term))
    for name, nominal in parts:
        at = np.searchsorted(grid, jittered[name])
        if name == "angle":
            counts, angle = quantised_angle(states["theta"][at], instruments.counts_per_rev,
                                            instruments.magnet_zero_rad)
            streams["angle"] = AngleStream(nominal, nominal.copy(), counts, angle,
                                           instruments.counts_per_rev)
            level = _commanded(switching, duration, jittered[name])
            streams["switching"] = SwitchingStream(nominal.copy(), level)
        else:
            noisy = states["y"][at] + instruments.laser_zero_m + rng.normal(
                0.0, instruments.laser_noise_m, len(at))
            digits = np.round(noisy / instruments.laser_resolution_m).astype(np.int64)
            streams["displacement"] = DisplacementStream(
                nominal, nominal.copy(), digits, digits * instruments.laser_resolution_m,
                np.zeros(len(at), dtype=np.int64))
    truth = {"t": result.t, "y": result.y, "ydot": result.ydot, "theta": result.theta,
             "thetadot": result.thetadot, "current": result.current}
    metadata = {"source": "simulation", "model": model.name,
                "displacement_resolution_m": repr(instruments.laser_resolution_m)}
    return SessionData(time.time_ns(), streams.get("angle"), streams.get("switching"),
                       streams.get("displacement"), [], metadata, truth)


def _commanded(switching: SwitchingInput | None, duration: float,
               times: np.ndarray) -> np.ndarray:
    """The commanded level (what A3 reads: the command, not the relay's conduction)."""
    if switching is None:
        return np.zeros(len(times), dtype=np.uint8)
    edge_times, edge_levels = switching.edges(duration)
    index = np.searchsorted(edge_times, times, side="right") - 1
    return np.asarray(edge_levels, dtype=np.uint8)[np.maximum(index, 0)]
