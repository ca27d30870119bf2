"""Writing a simulated session as the thesis's captures: the Arduino's text, byte for byte as
the table A.7 sketch prints it (the twins' encoder, `sim_devices.legacy_sketch`), and the
ILD1700's raw binary stream (`sim_devices.ild1700_protocol`), each on its own clock and
started at its own moment. The truth returned is stated in the terms the import can know:
the Arduino's stamps and the laser's value count."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from rig.model import RigModel, SwitchingInput, simulate
from rig.session_data import SessionData
from sim_devices.arduino import aeat_counts12, board_millis
from sim_devices.ild1700_protocol import binary_values, distance_digits
from sim_devices.legacy_sketch import legacy_line
from tests.identify.sessions import noise_rms

LOOP_PERIOD_S = 0.0027027  # about 370 lines per second, as the thesis measured
LATCH_S, A3_S, MILLIS_S = 120e-6, 14e-6, (240e-6, 290e-6, 340e-6)  # within one pass
COUNTS10 = 1024


@dataclass
class LegacyTruth:
    arduino: Path
    laser: Path
    # Laser time of an event minus its Arduino stamp (the millis() behind tim(), which the
    # decoder reports), at stamp 0. Laser time is the value count / rate, counted from the
    # value the capture starts in the middle of.
    offset_s: float
    rate_ppm: float  # laser clock rate relative to the Arduino's
    laser_zero_mm: float  # reading (from SMR) at the static equilibrium
    measuring_range_mm: float
    # The hanging pendulum's mean reading in the import's unwrapped angle (the first line
    # within ±π of the count 0): the read-out truncates, so half a count below the angle.
    angle_rest_rad: float
    laser_start_s: float  # plant time of the laser's first whole value
    laser_rate_hz: float

    def laser_time(self, plant_time: np.ndarray) -> np.ndarray:
        """[s] laser time (value count / rate) of events at these simulation times."""
        return plant_time - self.laser_start_s + 1.0 / self.laser_rate_hz


def _reading(theta: np.ndarray | float, magnet_zero_counts: int) -> np.ndarray:
    """The 10-bit read-out's position before truncation [counts], not wrapped."""
    return (np.asarray(theta) / (2 * math.pi) * 4096 + magnet_zero_counts) / 4


def write_legacy_captures(
    model: RigModel,
    switching: SwitchingInput | None,
    duration: float,
    directory: Path,
    seed: int,
    flick: float = 0.0,
    initial: np.ndarray | None = None,
    arduino_ppm: float = 1500.0,
    laser_start_s: float = 0.7349,
    magnet_zero_counts: int = 1234,
    rest_from_smr_mm: float = 10.0,
    measuring_range_mm: float = 20.0,
    laser_noise_um: float = 1.5,
    laser_rate_hz: float = 2500.0,
) -> LegacyTruth:
    rng = np.random.default_rng(seed)
    lines = int(duration / LOOP_PERIOD_S) - 2
    passes = 2e-4 + np.cumsum(np.full(lines, LOOP_PERIOD_S) + rng.normal(0.0, 2e-5, lines))
    to_plant = 1.0 / (1.0 + 1e-6 * arduino_ppm)  # board seconds -> plant seconds
    latch = (passes + LATCH_S) * to_plant
    laser_index = np.arange(int((duration - laser_start_s) * laser_rate_hz) - 1)
    laser_plant = laser_start_s + laser_index / laser_rate_hz
    grid = np.unique(np.concatenate([latch, laser_plant]))
    result = simulate(model, switching, duration, initial=initial, flick=flick, sample_times=grid)
    theta = np.interp(latch, grid, result.theta)
    counts10 = aeat_counts12(theta, magnet_zero_counts, 1, np.zeros(len(theta))) >> 2
    a3_board = passes + A3_S
    if switching is None:
        command = np.zeros(lines, dtype=np.int64)
    else:
        edge_t, edge_l = switching.edges(duration)
        command = edge_l[np.searchsorted(edge_t, a3_board * to_plant, side="right") - 1]
    millis = [board_millis(passes + offset) for offset in MILLIS_S]
    text = b"".join(
        legacy_line(int(a), int(b), int(c), int(n), 1023 * int(level))
        for a, b, c, n, level in zip(*millis, counts10, command, strict=True)
    )
    y = np.interp(laser_plant, grid, result.y)
    distance = rest_from_smr_mm + 1e3 * y + rng.normal(0.0, laser_noise_um * 1e-3, len(y))
    laser_bytes = binary_values(distance_digits(distance, measuring_range_mm)).tobytes()
    arduino_path, laser_path = directory / "arduino.txt", directory / "laser.bin"
    arduino_path.write_bytes(b"garbage at the start of the capture\r\n" + text)
    laser_path.write_bytes(b"\x13" + laser_bytes)  # the capture starts mid-value
    # An event read by A3 at board time b (plant time b·to_plant) carries the stamp
    # b − lag (millis() truncates and is read later in the pass) and is seen at laser time
    # b·to_plant − start + 1/rate (the cut value is the laser's value 0).
    stamp_lag = float(np.mean(a3_board - millis[2] * 1e-3))
    offset = stamp_lag * to_plant - laser_start_s + 1.0 / laser_rate_hz
    # The import reads the stamps on the loop's steady pace (rig.identify.imports.pacing),
    # which keeps their mean lag: the same offset.
    first = int(counts10[0])
    branch = (
        (first + COUNTS10 // 2) % COUNTS10
        - COUNTS10 // 2
        - math.floor(float(_reading(theta[0], magnet_zero_counts)))
    )
    rest = _reading(model.hanging_angle, magnet_zero_counts) - 0.5 + branch
    return LegacyTruth(
        arduino_path,
        laser_path,
        offset,
        1e6 * (to_plant - 1.0),
        rest_from_smr_mm,
        measuring_range_mm,
        float(rest) * 2 * math.pi / COUNTS10,
        laser_start_s,
        laser_rate_hz,
    )


def _moved(data: SessionData, signal: str, shift: float, scale: float) -> SessionData:
    """The session with one signal's times t put at shift + scale·t [s]."""
    if signal == "angle":
        assert data.angle is not None
        return SessionData(angle=replace(data.angle, time=shift + scale * data.angle.time))
    assert data.displacement is not None
    return SessionData(
        displacement=replace(data.displacement, time=shift + scale * data.displacement.time)
    )


def _best_clock(
    model: RigModel,
    times: np.ndarray,
    values: np.ndarray,
    signal: str,
    duration: float,
    initial: np.ndarray | None,
    flick: float,
) -> tuple[float, float]:
    """(shift [s], scale) putting the session's times on the simulation's clock."""
    fine = np.arange(0.0, duration, 2e-4)
    truth = simulate(model, None, duration, initial=initial, flick=flick, sample_times=fine)
    true_values = truth.theta if signal == "angle" else truth.y
    good = np.isfinite(values)
    times, values = times[good], values[good]

    def cost(clock: np.ndarray, step: int = 1) -> float:
        moved = clock[0] + (1.0 + 1e-6 * clock[1]) * times[::step]
        inside = moved < fine[-1]
        error = values[::step][inside] - np.interp(moved[inside], fine, true_values)
        return float(np.var(error))

    # A millisecond grid of shifts on a few thousand samples, then shift and rate [ppm]
    # together from the best of them.
    sparse = max(1, len(times) // 4000)
    shifts = np.arange(0.0, 1.0, 1e-3)
    coarse = float(shifts[np.argmin([cost(np.array([s, 0.0]), sparse) for s in shifts])])
    best = minimize(
        cost,
        np.array([coarse, 0.0]),
        method="Nelder-Mead",
        options={
            "initial_simplex": [[coarse, 0.0], [coarse + 5e-4, 0.0], [coarse, 200.0]],
            "xatol": 1e-7,
            "fatol": 1e-14,
        },
    )
    return float(best.x[0]), 1.0 + 1e-6 * float(best.x[1])


def imported_noise_rms(
    model: RigModel,
    data: SessionData,
    signal: str,
    duration: float,
    initial: np.ndarray | None = None,
    flick: float = 0.0,
    within: list[tuple[float, float]] | None = None,
) -> float:
    """`sessions.noise_rms` (what a perfect model leaves as residual) for an imported
    capture of an unforced run. Its clock starts at its first sample, not at the
    simulation's t = 0, and may run a few ppm off (an Arduino's rate is known only as well
    as it was measured); the windows' fitted initial states absorb a shift in each window,
    so the times are first put on the simulation's clock by the shift and scale that fit
    the truth best."""
    stream = data.angle if signal == "angle" else data.displacement
    assert stream is not None
    values = stream.angle if signal == "angle" else stream.displacement
    shift, scale = _best_clock(model, stream.time, values, signal, duration, initial, flick)
    return noise_rms(
        model,
        _moved(data, signal, shift, scale),
        signal,
        duration,
        initial=initial,
        flick=flick,
        within=None
        if within is None
        else [(shift + scale * a, shift + scale * b) for a, b in within],
    )
