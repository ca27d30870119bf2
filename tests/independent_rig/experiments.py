"""Experiments on the independent rig, written as thesis-format captures with their truth.

Each function draws a rig (`draw_physics`) and a capture set-up (`draw_setup`) from its seed,
integrates the motion (`physics.integrate`) and writes the files an old set-up would have left:
the Arduino sketch's text, the ILD1700's raw bytes and the generator's point file. The truth
says, in the terms an import can know, what the files hold: the Arduino time → laser time map,
the rest reading of the encoder, the laser's zero, the drawn physics."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tests.independent_rig import formats
from tests.independent_rig.physics import IDEAL, ZERO_CROSS, Physics, Trajectory, integrate

# Within one loop pass of the sketch (µs after its start): A3 read, encoder latched, the
# three millis() calls of mins(), secs(), tim().
A3_AT, LATCH_AT, MILLIS_AT = 14e-6, 120e-6, (240e-6, 290e-6, 340e-6)


@dataclass
class Setup:
    """How the captures were made: clocks, starts, sensor set-up and faults."""

    board: str = formats.UNO
    initial_hours: int = 2
    uptime_at_zero_s: float = 300.0  # board uptime at simulation time 0
    arduino_ppm: float = 0.0  # how fast the board's clock runs
    laser_ppm: float = 0.0  # how fast the laser's clock runs (a quartz: tens of ppm)
    generator_ppm: float = 0.0
    line_period_s: float = 2.7027e-3
    line_jitter_s: float = 1e-5
    arduino_open_s: float = 3.0  # simulation time the terminal opened (None: no capture)
    arduino_s: float = 0.0  # its length (0: no Arduino capture)
    laser_start_s: float = 0.5  # simulation time of the laser's first whole value
    laser_s: float = 0.0  # its length (0: no laser capture)
    laser_rate_hz: float = 2500.0
    measuring_range_mm: float = 20.0
    laser_zero_mm: float = 10.0  # reading from SMR at y = 0
    laser_noise_mm: float = 1.5e-3
    magnet_zero_counts12: int = 1234
    dropouts: list[tuple[float, float]] = field(default_factory=list)  # (start, length) [s]
    noise_burst: tuple[float, int] | None = None  # (simulation time, bytes) in the text


@dataclass
class Capture:
    """The files written and what they hold."""

    physics: Physics
    setup: Setup
    trajectory: Trajectory
    arduino: Path | None = None
    laser: Path | None = None
    waveform: Path | None = None
    point_rate: float = 0.0
    stamp_lag_s: float = 0.0  # mean of (A3 reading's board time − its line's stamp)
    first_reading: float = 0.0  # the first line's 10-bit reading before truncation
    first_count: int = 0
    drive_start_s: float = math.nan  # simulation time the switching started
    release_s: float = 0.0  # simulation time the motion was let go (free experiments)
    notes: dict[str, object] = field(default_factory=dict)

    def plant_time_of_arduino(self, arduino_s: np.ndarray) -> np.ndarray:
        """Simulation time of the moment an import's Arduino time (the lines' stamp clock
        [s], read on the loop's pace) stands for."""
        s = self.setup
        return (np.asarray(arduino_s) + self.stamp_lag_s - s.uptime_at_zero_s) / (
            1.0 + 1e-6 * s.arduino_ppm)

    def laser_time(self, plant_s: np.ndarray) -> np.ndarray:
        """Laser time (value index / nominal rate, the first whole value index 0: the half
        value the capture starts inside is junk to the decoder and takes no place)."""
        s = self.setup
        return (np.asarray(plant_s) - s.laser_start_s) * (1.0 + 1e-6 * s.laser_ppm)

    def offset_at(self, arduino_s: float) -> float:
        """Laser time minus Arduino time of one event, at this Arduino time [s]."""
        return float(self.laser_time(self.plant_time_of_arduino(arduino_s)) - arduino_s)

    @property
    def rate_ppm(self) -> float:
        """How much faster the laser's clock runs than the Arduino's [ppm]."""
        s = self.setup
        return 1e6 * ((1.0 + 1e-6 * s.laser_ppm) / (1.0 + 1e-6 * s.arduino_ppm) - 1.0)

    def reading(self, theta: np.ndarray | float) -> np.ndarray:
        """The 10-bit read-out's position before truncation [counts], not wrapped."""
        return (np.asarray(theta) / (2 * math.pi) * 4096 + self.setup.magnet_zero_counts12) / 4

    @property
    def angle_rest_rad(self) -> float:
        """The hanging pendulum's mean reading in the import's unwrapped angle (the first
        line put within ±π of count 0), for a pendulum that turned no whole turn since the
        first line; compare modulo 2π otherwise. Truncation puts it half a count low."""
        branch = ((self.first_count + 512) % 1024 - 512) - math.floor(self.first_reading)
        rest = float(self.reading(self.physics.hanging_angle)) - 0.5 + branch
        return rest * 2 * math.pi / 1024


def _u(rng: np.random.Generator, low: float, high: float) -> float:
    return float(rng.uniform(low, high))


def draw_physics(rng: np.random.Generator) -> Physics:
    """A rig from wide physical ranges (not the thesis's values)."""
    m1, m2 = _u(rng, 0.012, 0.03), _u(rng, 0.012, 0.03)
    l1, l2 = _u(rng, 0.025, 0.05), _u(rng, 0.025, 0.05)
    return Physics(
        support_mass=_u(rng, 1.2, 2.2), conductor_mass=_u(rng, 0.25, 0.5),
        m1=m1, m2=m2, l1=l1, l2=l2,
        j1=m1 * l1**2 * _u(rng, 0.05, 0.15), j2=m2 * l2**2 * _u(rng, 0.05, 0.15),
        half_angle=math.radians(float(rng.choice([12.5, 22.5, 30.0, 45.0]))),
        stiffness=_u(rng, 200.0, 420.0), damping_y=_u(rng, 0.1, 0.5),
        coulomb_y=_u(rng, 0.05, 0.3), damping_theta=_u(rng, 0.3e-5, 3e-5),
        coulomb_theta=_u(rng, 0.5e-3, 2.5e-3), impact_height=_u(rng, 0.012, 0.03),
        # The swing A/(B√(π/2)) of 0.5–3 mH over a Gaussian 20–45 mm wide, the conductor
        # at rest 0.7–1.1 widths out (the pull grows as it rises, as on the thesis's rig).
        inductance_base=_u(rng, 1e-3, 4e-3),
        inductance_width=(width := _u(rng, 0.02, 0.045)),
        inductance_area=_u(rng, 0.5e-3, 3e-3) * width * math.sqrt(math.pi / 2),
        gap_at_rest=width * _u(rng, 0.7, 1.1),
        resistance=_u(rng, 0.5, 5.0), mains_hz=_u(rng, 49.95, 50.05),
        mains_phase=_u(rng, -math.pi, math.pi),
    )


def draw_setup(rng: np.random.Generator, board: str | None = None) -> Setup:
    """Clocks, starts, laser set-up and faults from wide ranges."""
    chosen = board if board is not None else str(rng.choice([formats.UNO, formats.EVERY_MS]))
    measuring_range = float(rng.choice([20.0, 50.0]))
    return Setup(
        board=chosen, initial_hours=int(rng.integers(0, 4)),
        uptime_at_zero_s=_u(rng, 60.0, 1800.0),  # powered minutes before
        arduino_ppm=_u(rng, -5000.0, 5000.0), laser_ppm=_u(rng, -50.0, 50.0),
        generator_ppm=_u(rng, -50.0, 50.0),
        line_period_s=_u(rng, 2.55e-3, 2.85e-3),
        laser_start_s=_u(rng, 0.2, 1.0),
        measuring_range_mm=measuring_range,
        laser_zero_mm=_u(rng, 0.35, 0.65) * measuring_range,
        laser_noise_mm=_u(rng, 1e-3, 3e-3),
        magnet_zero_counts12=int(rng.integers(0, 4096)),
    )


def _draw_faults(rng: np.random.Generator, setup: Setup) -> Setup:
    """Laser dropouts (a few short ones, one long) and one burst of line noise."""
    start, end = setup.laser_start_s, setup.laser_start_s + setup.laser_s
    dropouts = [(_u(rng, start, end - 0.1), _u(rng, 0.002, 0.05))
                for _ in range(int(rng.integers(3, 12)))]
    dropouts.append((_u(rng, start, end - 0.5), _u(rng, 0.1, 0.4)))
    burst = None
    if setup.arduino_s > 2.0:
        burst = (_u(rng, setup.arduino_open_s + 1.0, setup.arduino_open_s + setup.arduino_s
                    - 1.0), int(rng.integers(20, 300)))
    return replace(setup, dropouts=dropouts, noise_burst=burst)


def _board_time(setup: Setup, plant: np.ndarray) -> np.ndarray:
    return setup.uptime_at_zero_s + np.asarray(plant) * (1.0 + 1e-6 * setup.arduino_ppm)


def _plant_time(setup: Setup, board: np.ndarray) -> np.ndarray:
    return (np.asarray(board) - setup.uptime_at_zero_s) / (1.0 + 1e-6 * setup.arduino_ppm)


def _command_at(times: np.ndarray, levels: np.ndarray, t: np.ndarray) -> np.ndarray:
    if len(times) == 0:
        return np.zeros(len(t), dtype=np.int64)
    index = np.searchsorted(times, t, side="right") - 1
    return np.where(index >= 0, levels[np.clip(index, 0, None)], 0)


def _write_arduino(capture: Capture, path: Path, rng: np.random.Generator,
                   command_times: np.ndarray, command_levels: np.ndarray,
                   held: tuple[float, float] | None) -> None:
    """The sketch's text from the terminal's opening to its end: a first line cut where the
    port opened, a burst of line noise if the set-up has one."""
    s = capture.setup
    b_open = float(_board_time(s, s.arduino_open_s))
    b_end = float(_board_time(s, s.arduino_open_s + s.arduino_s))
    count = int((b_end - b_open) / s.line_period_s) + 2
    # The pace wanders a little (the digits printed change) and jitters.
    wander = 1.0 + 0.004 * np.sin(2 * math.pi * np.arange(count) * s.line_period_s / 7.3)
    periods = s.line_period_s * wander + rng.normal(0.0, s.line_jitter_s, count)
    passes = b_open - _u(rng, 0.0, s.line_period_s) + np.cumsum(periods)
    passes = passes[passes < b_end]
    theta = capture.trajectory.theta(_plant_time(s, passes + LATCH_AT))
    if held is not None:  # held by hand before the release
        theta = np.where(_plant_time(s, passes + LATCH_AT) < held[0], held[1], theta)
    reading = capture.reading(theta)
    counts = (np.floor(reading * 4).astype(np.int64) % 4096) >> 2
    command = _command_at(command_times, command_levels, _plant_time(s, passes + A3_AT))
    a3 = np.where(command == 1, 1023 - rng.integers(0, 6, len(passes)),
                  rng.integers(0, 3, len(passes)))
    reads = [formats.millis(passes + at, s.board) for at in MILLIS_AT]
    text = formats.sketch_text(*reads, counts, a3, s.initial_hours)
    capture.stamp_lag_s = float(np.mean(passes + A3_AT - reads[2] * 1e-3))
    capture.first_reading, capture.first_count = float(reading[1]), int(counts[1])
    first_end = text.index(b"\n") + 1
    text = text[int(rng.integers(1, first_end - 1)):]  # the port opened inside line 0
    if s.noise_burst is not None:
        at = int(np.searchsorted(passes, _board_time(s, s.noise_burst[0])) * len(text)
                 / len(passes))
        noise = rng.choice(np.frombuffer(b"0123456789 -\r\n\x00\xff~?", np.uint8),
                           s.noise_burst[1])
        text = text[:at] + noise.tobytes() + text[at + s.noise_burst[1]:]
    path.write_bytes(text)


def _write_laser(capture: Capture, path: Path, rng: np.random.Generator,
                 held: tuple[float, float] | None) -> None:
    """The laser's bytes from a value cut in half (the capture started inside it)."""
    s = capture.setup
    count = int(s.laser_s * s.laser_rate_hz)
    plant = s.laser_start_s + (np.arange(count) - 1) / (s.laser_rate_hz * (1 + 1e-6 * s.laser_ppm))
    y = capture.trajectory.y(plant)
    if held is not None:
        y = np.where(plant < held[0], held[1], y)
    distance = s.laser_zero_mm + 1e3 * y + rng.normal(0.0, s.laser_noise_mm, count)
    digits = formats.laser_digits(distance, s.measuring_range_mm)
    for start, length in s.dropouts:
        digits[(plant >= start) & (plant < start + length)] = formats.NO_OBJECT
    path.write_bytes(formats.laser_bytes(digits)[1:])


def _periodic_commands(frequency: float, point_rate: float, start: float, end: float,
                       ppm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A square wave of whole points at `point_rate`, looped from `start` (the generator's
    output switched on), on the generator's clock: (the loop's levels, edge times, levels)."""
    half = max(1, round(point_rate / frequency / 2))
    loop = np.array([1] * half + [0] * half, dtype=np.int64)
    return (loop, *_looped_edges(loop, point_rate, start, end, ppm))


def _looped_edges(loop: np.ndarray, point_rate: float, start: float, end: float, ppm: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    step = 1.0 / (point_rate * (1.0 + 1e-6 * ppm))
    n = int((end - start) / step) + 1
    levels = loop[np.arange(n) % len(loop)]
    times = start + step * np.arange(n)
    change = np.concatenate(([True], levels[1:] != levels[:-1]))
    return times[change], levels[change]


def _tuned_volts(physics: Physics, target_pp_m: float, command: tuple[np.ndarray, np.ndarray],
                 settle_s: float) -> float:
    """The supply amplitude that gives the support `target_pp_m` peak to peak under this
    switching (bisection on a logarithmic scale: the pull grows faster than linearly as the
    support rises into the coil)."""
    low, high = 3.0, 60.0
    for _ in range(8):
        volts = math.sqrt(low * high)
        trial = replace(physics, supply_volts=volts)
        path = integrate(trial, settle_s + 1.5, np.zeros(5), *command, dt=2e-5)
        pp = float(np.ptp(path.state[path.time > settle_s, 0]))
        low, high = (volts, high) if pp < target_pp_m else (low, volts)
    return math.sqrt(low * high)


def driven(seed: int, directory: Path, duration_s: float = 40.0, board: str | None = None,
           relay: int | None = None, frequency_hz: float = 5.0, point_rate: float = 30.0,
           rotating: bool = True, support_pp_m: float | None = None,
           physics: Physics | None = None, faults: bool = True,
           drive_inside_captures: bool = True) -> Capture:
    """A driven run captured with both files and the generator's point file: periodic
    switching at `frequency_hz`, the support moving 4–5 mm peak to peak, the pendulum flicked
    into rotation in step with the forcing (`rotating`), the Arduino's capture starting a few
    seconds after the laser's. `relay`: IDEAL or ZERO_CROSS (drawn when None). `physics`:
    given (its voltage tuned all the same) or drawn. With `drive_inside_captures` False the
    switching runs before both captures start (a periodic drive whose start neither saw)."""
    rng = np.random.default_rng(seed)
    drawn = draw_physics(rng)
    base = physics if physics is not None else drawn
    relay_kind = relay if relay is not None else int(rng.choice([IDEAL, ZERO_CROSS]))
    base = replace(base, relay=relay_kind)
    setup = draw_setup(rng, board)
    lead = _u(rng, 1.0, 6.0)
    setup = replace(setup, arduino_open_s=setup.laser_start_s + lead, arduino_s=duration_s,
                    laser_s=duration_s + lead + _u(rng, 0.5, 3.0))
    if faults:
        setup = _draw_faults(rng, setup)
    end = setup.laser_start_s + setup.laser_s + 0.05
    drive_start = (setup.arduino_open_s + _u(rng, 1.0, 3.0) if drive_inside_captures
                   else _u(rng, 0.0, 0.1))
    loop, times, levels = _periodic_commands(frequency_hz, point_rate, drive_start, end,
                                             setup.generator_ppm)
    target = support_pp_m if support_pp_m is not None else _u(rng, 4e-3, 5e-3)
    volts = _tuned_volts(base, target, (times - drive_start + 0.2, levels), 2.5)
    tuned = replace(base, supply_volts=volts)
    kicks = []
    if rotating:
        # The flick: a push to one turn per forcing period, once the support swings steadily.
        kicks.append((drive_start + _u(rng, 2.0, 3.0), 2 * math.pi * frequency_hz))
    path = integrate(tuned, end, np.zeros(5), times, levels, kicks)
    capture = Capture(tuned, setup, path, point_rate=point_rate, drive_start_s=drive_start)
    directory.mkdir(parents=True, exist_ok=True)
    capture.arduino, capture.laser = directory / "arduino.txt", directory / "laser.bin"
    capture.waveform = directory / "wave.txt"
    _write_arduino(capture, capture.arduino, rng, times, levels, None)
    _write_laser(capture, capture.laser, rng, None)
    capture.waveform.write_text(formats.point_file_text(loop), encoding="ascii")
    capture.notes = {"support_pp_m": float(np.ptp(path.state[path.time > drive_start + 1, 0])),
                     "relay": "zero-cross" if relay_kind == ZERO_CROSS else "ideal",
                     "rotations": float(abs(path.state[-1, 2] - path.state[0, 2]) / (2 * math.pi)),
                     "openings": int(np.sum(levels == 0))}
    return capture


def free_vibration(seed: int, directory: Path, duration_s: float = 10.0,
                   release_height_m: float | None = None, held_s: float | None = None,
                   physics: Physics | None = None, with_arduino: bool = False,
                   faults: bool = True, board: str | None = None) -> Capture:
    """The support held up by hand, then let go: it rings down and dry friction stops it
    within a few cycles (the pendulums hang on it as in the model). Laser capture (and the
    Arduino's, `with_arduino`); `held_s` of holding before the release."""
    rng = np.random.default_rng(seed)
    drawn = draw_physics(rng)
    base = physics if physics is not None else drawn
    setup = draw_setup(rng, board)
    height = release_height_m if release_height_m is not None else _u(rng, 3e-3, 8e-3)
    hold = held_s if held_s is not None else _u(rng, 0.5, 2.0)
    release = setup.laser_start_s + hold
    setup = replace(setup, laser_s=duration_s,
                    arduino_open_s=setup.laser_start_s + _u(rng, -0.2, 0.2),
                    arduino_s=duration_s - 0.5 if with_arduino else 0.0)
    if faults:
        setup = replace(_draw_faults(rng, setup), noise_burst=None)
    end = setup.laser_start_s + duration_s + 0.05
    initial = np.array([height, 0.0, base.hanging_angle, 0.0, 0.0])
    path = integrate(base, end - release, initial)
    shifted = Trajectory(path.time + release, path.state, path.conduction_times,
                         path.conduction_levels)
    capture = Capture(base, setup, shifted, release_s=release)
    directory.mkdir(parents=True, exist_ok=True)
    capture.laser = directory / "laser.bin"
    _write_laser(capture, capture.laser, rng, (release, height))
    if with_arduino:
        capture.arduino = directory / "arduino.txt"
        _write_arduino(capture, capture.arduino, rng, np.zeros(0), np.zeros(0, np.int64),
                       (release, base.hanging_angle))
    moving = np.abs(path.state[:, 1]) > 1e-4
    capture.notes = {"release_height_m": height,
                     "motion_s": float(path.time[moving][-1]) if moving.any() else 0.0}
    return capture


def free_decay(seed: int, directory: Path, duration_s: float = 20.0,
               release_angle_rad: float | None = None, held_s: float | None = None,
               physics: Physics | None = None, faults: bool = True,
               board: str | None = None) -> Capture:
    """The support clamped, the pendulum held at `release_angle_rad` from hanging (about
    135°) and let go: an Arduino capture of the swing decaying."""
    rng = np.random.default_rng(seed)
    drawn = draw_physics(rng)
    base = physics if physics is not None else drawn
    setup = draw_setup(rng, board)
    angle = release_angle_rad if release_angle_rad is not None else math.radians(
        _u(rng, 100.0, 150.0))
    hold = held_s if held_s is not None else _u(rng, 0.5, 2.0)
    setup = replace(setup, arduino_open_s=_u(rng, 0.2, 1.0), arduino_s=duration_s)
    if faults:
        setup = replace(setup, noise_burst=(
            _u(rng, setup.arduino_open_s + 1.0, setup.arduino_open_s + duration_s - 1.0),
            int(rng.integers(20, 300))))
    release = setup.arduino_open_s + hold
    end = setup.arduino_open_s + duration_s + 0.05
    start_angle = base.hanging_angle + angle
    path = integrate(base, end - release, np.array([0.0, 0.0, start_angle, 0.0, 0.0]),
                     clamp_support=True)
    shifted = Trajectory(path.time + release, path.state, path.conduction_times,
                         path.conduction_levels)
    capture = Capture(base, setup, shifted, release_s=release)
    directory.mkdir(parents=True, exist_ok=True)
    capture.arduino = directory / "arduino.txt"
    _write_arduino(capture, capture.arduino, rng, np.zeros(0), np.zeros(0, np.int64),
                   (release, start_angle))
    capture.notes = {"release_angle_rad": angle}
    return capture
