"""The plant behind the twins: `rig.model.Simulation` advanced in step with a paced clock.

The relay follows the twin generator's output. The generator hands the plant a switching
signal (its looped waveform memory) and the plant time it starts; the plant computes the
exact switching edges from it, passes them through the model's relay terms (an SSR that waits
for a zero crossing, say) and advances the simulation in segments that end at each edge,
calling `set_relay` there. Flicks (`kick`) are applied the same way, at their exact times.

The plant stores its states on a fixed grid (`history_rate_hz`), kept for `truth_keep_s`;
devices read states at their own sample instants by cubic Hermite interpolation in y and θ
(whose time derivatives ẏ and θ̇ are states too; the error is far below any sensor's
resolution) and linearly in ẏ, θ̇ and i. The plant runs ahead of the clock by `lead_s` so
samples are ready before the devices need them; anything that changes the future (a new
generator output, a flick) takes effect at the earliest at the plant's horizon, the time it
has computed up to, and the plant reports the time it really took effect."""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from rig.model import RigModel, Simulation
from rig.model.simulation import SwitchingInput
from sim_devices.clock import PlantClock
from sim_devices.config import Flick, PlantConfig

# How far back the relay terms see the commanded edges; delays they add must stay below it.
RELAY_TERM_LOOKBACK_S = 0.1
# How much of the true signal either side of the samples the sensor terms see (their time
# shifts, the library's latencies, are within ±0.05 s).
SENSOR_TERM_MARGIN_S = 0.06
# The state each instrument's signal is.
SIGNAL_COLUMNS = {"y": 0, "theta": 2}


@dataclass(frozen=True)
class DriveChange:
    """From `time` on, the relay command follows `signal` (its time 0 at `time`), or is off."""

    time: float
    signal: SwitchingInput | None


@dataclass
class PlantTruth:
    """What really happened, for tests: states on the plant's grid and the exact events."""

    t: np.ndarray  # [s] plant time
    states: np.ndarray  # (len(t), 5): y, ẏ, θ, θ̇, i
    command_edges: tuple[np.ndarray, np.ndarray]  # generator output (times, levels 0/1)
    conduction_edges: tuple[np.ndarray, np.ndarray]  # relay conduction after relay terms
    drive_changes: list[tuple[float, bool]]  # (time a generator change took effect, output on)
    kicks: list[tuple[float, float]]  # (time, added θ̇ [rad/s])
    impact_times: np.ndarray  # [s]


class _EdgeHistory:
    """Level changes of a 0/1 signal, level 0 before the first; trimmed to a time window."""

    def __init__(self) -> None:
        self.times: list[float] = [0.0]
        self.levels: list[int] = [0]

    @property
    def level(self) -> int:
        return self.levels[-1]

    def append(self, time: float, level: int) -> bool:
        if level == self.levels[-1]:
            return False
        self.times.append(time)
        self.levels.append(level)
        return True

    def level_at(self, times: np.ndarray) -> np.ndarray:
        index = np.searchsorted(np.asarray(self.times), times, side="right") - 1
        return np.asarray(self.levels, dtype=np.uint8)[np.maximum(index, 0)]

    def since(self, t_from: float) -> tuple[np.ndarray, np.ndarray]:
        """The level at `t_from` (stamped `t_from`) and every change after it."""
        first = max(int(np.searchsorted(np.asarray(self.times), t_from, side="right")) - 1, 0)
        times = np.array([t_from, *self.times[first + 1 :]])
        return times, np.array(self.levels[first:], dtype=np.int64)

    def trim(self, t_keep: float) -> None:
        drop = int(np.searchsorted(np.asarray(self.times), t_keep, side="right")) - 1
        if drop > 0:
            del self.times[:drop]
            del self.levels[:drop]


class Plant:
    """The simulated rig, paced by `clock`. Thread-safe; `start()` runs it in a thread."""

    def __init__(self, model: RigModel, config: PlantConfig, clock: PlantClock) -> None:
        self.model = model
        self.config = config
        self.clock = clock
        self._lock = threading.RLock()
        initial = None if config.initial_state is None else np.array(config.initial_state)
        self._sim = Simulation(model, initial=initial)
        self._dt = 1.0 / config.history_rate_hz
        self._capacity = math.ceil(config.truth_keep_s * config.history_rate_hz) + 2
        self._ring = np.empty((self._capacity, 5))
        self._ring[0] = self._sim.state
        self._latest = 0  # grid index of the newest stored state (== the horizon)
        self._drives: list[DriveChange] = [DriveChange(0.0, None)]
        self._commanded = _EdgeHistory()
        self._conducting = _EdgeHistory()
        self._schedule(config.flicks, 0.0)
        self._kicks: list[tuple[float, float]] = []
        self._drive_log: list[tuple[float, bool]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None  # what stopped the thread, if anything

    def _schedule(self, flicks: Sequence[Flick], since: float) -> None:
        """`flicks` as the plant's, from plant time `since`: those at a time from then on,
        those after the output's first switch-on from the next one."""
        self._pending_kicks = sorted(
            (f.at_s, f.dtheta_dot_rad_s) for f in flicks if f.at_s is not None and f.at_s >= since
        )
        self._kicks_after_on = [  # scheduled when the output first goes on
            (f.after_output_on_s, f.dtheta_dot_rad_s)
            for f in flicks if f.after_output_on_s is not None
        ]
        self._output_was_on = False

    # ------------------------------------------------------------------ running
    def start(self) -> None:
        if not self.clock.started:
            self.clock.start()
        self._thread = threading.Thread(target=self._run, name="plant", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.config.step_s):
                self.advance_to(self.clock.now() + self.config.lead_s * self.clock.speed)
        except BaseException as error:  # kept for TwinRig to report
            self.error = error
            raise

    @property
    def horizon(self) -> float:
        """Plant time [s] computed up to; the past is fixed, the future can still change."""
        with self._lock:
            return self._latest * self._dt

    def advance_to(self, t_end: float) -> None:
        """Compute the plant up to the last grid point at or before `t_end`."""
        with self._lock:
            k_end = math.floor(t_end / self._dt)
            if k_end <= self._latest:
                return
            # Long steps in bounded pieces, so the ring never wraps within one call.
            while self._latest < k_end:
                self._advance_grid(min(k_end, self._latest + self._capacity // 2))

    def _advance_grid(self, k_end: int) -> None:
        t_start, t_end = self._latest * self._dt, k_end * self._dt
        events: list[tuple[float, int, float]] = []  # (time, 0 relay / 1 kick, value)
        for time, level in zip(*self._command_changes(t_start, t_end), strict=True):
            self._commanded.append(time, level)
        for time, level in zip(*self._conduction_changes(t_start, t_end), strict=True):
            events.append((time, 0, float(level)))
        while self._pending_kicks and self._pending_kicks[0][0] <= t_end:
            time, delta = self._pending_kicks.pop(0)
            events.append((max(time, t_start), 1, delta))
        events.sort(key=lambda event: event[:2])  # stable: same-time changes keep their order
        next_k = self._latest + 1
        for time, kind, value in events:
            next_k = self._integrate(next_k, time)
            if kind == 0:
                if self._conducting.append(time, int(value)):
                    self._sim.set_relay(bool(value))
            else:
                self._sim.kick(value)
                self._kicks.append((time, value))
        self._integrate(next_k, t_end, k_end)
        self._latest = k_end
        while len(self._drives) > 1 and self._drives[1].time <= t_end:
            self._drives.pop(0)  # superseded within what is computed
        t_keep = t_end - self.config.truth_keep_s
        self._commanded.trim(t_keep - RELAY_TERM_LOOKBACK_S)
        self._conducting.trim(t_keep)

    def _integrate(self, next_k: int, t_until: float, last_k: int | None = None) -> int:
        """Advance the simulation to `t_until`, storing the states of grid points up to
        `last_k` (default: the last one at or before `t_until`); returns the next grid index
        still to store."""
        if last_k is None:
            last_k = math.floor(t_until / self._dt)
            if last_k * self._dt > t_until:
                last_k -= 1
        grid = np.arange(next_k, last_k + 1) * self._dt
        if t_until > self._sim.time or len(grid):
            states = self._sim.advance(max(t_until, self._sim.time), grid)
            self._ring[np.arange(next_k, last_k + 1) % self._capacity] = states
        return max(next_k, last_k + 1)

    def _command_changes(self, t_start: float, t_end: float) -> tuple[list[float], list[int]]:
        """The generator's output changes in (t_start, t_end], from the drive timeline."""
        times: list[float] = []
        levels: list[int] = []
        for index, drive in enumerate(self._drives):
            piece_end = self._drives[index + 1].time if index + 1 < len(self._drives) else math.inf
            lo, hi = max(drive.time, t_start), min(piece_end, t_end)
            if hi <= lo:
                continue  # a piece starting exactly at t_end begins the next window
            if drive.signal is None:
                piece_times, piece_levels = np.array([lo]), np.array([0])
            else:
                local_times, piece_levels = drive.signal.edges(hi - drive.time, lo - drive.time)
                # The signal's edges lie in its own [lo, hi): back in plant time, keep them
                # there whatever the rounding, the first being the level at lo itself.
                piece_times = np.clip(np.asarray(local_times, dtype=float) + drive.time, lo, hi)
                piece_times[0] = lo
            times.extend(piece_times.tolist())
            levels.extend(np.asarray(piece_levels).astype(int).tolist())
        return times, levels

    def _conduction_changes(self, t_start: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
        """When the circuit really switches in (t_start, t_end]: the commanded edges through
        the model's relay terms (identity when it has none)."""
        window_start = t_start - RELAY_TERM_LOOKBACK_S if self.model.relay_terms else t_start
        times, levels = self._commanded.since(window_start)
        for term in self.model.relay_terms:
            times, levels = term.transform(times, levels, self.model.term_values(term))
            times, levels = np.asarray(times, dtype=float), np.asarray(levels, dtype=np.int64)
        # A change the terms moved past t_end (a late relay) is the next window's: that one
        # looks back far enough to find its command again.
        keep = (times >= t_start) & (times <= t_end)
        return np.maximum(times[keep], t_start), levels[keep]

    # ------------------------------------------------------------------ inputs
    def set_drive(self, signal: SwitchingInput | None, requested_time: float) -> float:
        """The generator's output from `requested_time` on: `signal` looped from its time 0, or
        off (None). Returns the plant time it takes effect (not before the horizon)."""
        with self._lock:
            effective = max(requested_time, self._latest * self._dt)
            first_on = signal is not None and not self._output_was_on
            if first_on and self.config.output_on_mains_phase_rad is not None:
                effective = self._next_mains_phase(effective, self.config.output_on_mains_phase_rad)
            while self._drives and self._drives[-1].time >= effective:
                self._drives.pop()
            self._drives.append(DriveChange(effective, signal))
            self._drive_log.append((effective, signal is not None))
            if first_on:
                self._output_was_on = True
                self._pending_kicks += [(effective + after, d) for after, d in self._kicks_after_on]
                self._pending_kicks.sort()
            return effective

    def _next_mains_phase(self, time: float, phase: float) -> float:
        """The first plant time from `time` on at which the supply's phase is `phase`."""
        values = self.model.values
        omega = 2 * math.pi * values["supply.frequency"]
        wait = (phase - values["supply.phase"] - omega * time) % (2 * math.pi)
        return time + wait / omega

    def kicks(self) -> list[tuple[float, float]]:
        """Every flick applied or scheduled: (plant time, added θ̇ [rad/s]), in time order."""
        with self._lock:
            return sorted(self._kicks + self._pending_kicks)

    @property
    def supply_voltage(self) -> float:
        """The supply amplitude the plant runs at now [V]."""
        with self._lock:
            return float(self.model.values["supply.voltage"])

    def set_supply_voltage(self, volts: float) -> float:
        """The supply amplitude from the horizon on (the past is fixed); returns that time."""
        with self._lock:
            self.model = self.model.with_voltage(volts)
            self._sim.set_values(self.model)
            return self._latest * self._dt

    def kick(self, delta_theta_dot: float, at: float | None = None) -> float:
        """A flick adding `delta_theta_dot` [rad/s] to θ̇ at plant time `at` (default: as soon
        as possible). Returns the time it takes effect."""
        with self._lock:
            effective = max(at if at is not None else 0.0, self._latest * self._dt)
            self._pending_kicks.append((effective, delta_theta_dot))
            self._pending_kicks.sort()
            return effective

    def reset(self, flicks: Sequence[Flick] = ()) -> float:
        """The rig put back as it started (hanging at rest, or the config's initial state),
        from the time its output and current are off, with `flicks` as its flicks from then on
        (a campaign's next run, without a new plant). Returns that plant time. Refused while
        the output is on."""
        with self._lock:
            last = self._drives[-1]
            if last.signal is not None:
                raise RuntimeError("the generator's output is on: the plant is not put to rest")
            # Past the switch-off and any late relay opening it causes: the current is off.
            self.advance_to(last.time + RELAY_TERM_LOOKBACK_S)
            initial = self.config.initial_state
            self._sim.reset_state(
                self.model.rest_state() if initial is None else np.array(initial)
            )
            self._ring[self._latest % self._capacity] = self._sim.state
            since = self._latest * self._dt
            self._schedule(flicks, since)
            return since

    # ------------------------------------------------------------------ outputs
    def states_at(self, times: np.ndarray) -> np.ndarray:
        """States (len(times), 5) at plant times `times`, computing ahead if needed. Raises
        ValueError for times older than the kept history."""
        times = np.asarray(times, dtype=float)
        if not len(times):
            return np.empty((0, 5))
        with self._lock:
            if times.max() > self._latest * self._dt:
                self.advance_to(times.max() + self._dt)
            oldest = max(0, self._latest - self._capacity + 1)
            position = times / self._dt
            k = np.minimum(np.floor(position).astype(np.int64), self._latest - 1)
            if k.min() < oldest:
                raise ValueError(f"plant history before {oldest * self._dt:.3f} s is gone")
            k = np.maximum(k, 0)
            s = (position - k)[:, None]
            a, b = self._ring[k % self._capacity], self._ring[(k + 1) % self._capacity]
        out = a + (b - a) * s  # linear in every state...
        h00 = 2 * s**3 - 3 * s**2 + 1  # ...then cubic Hermite in y and θ
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        for position_index, velocity_index in ((0, 1), (2, 3)):
            out[:, position_index] = (
                h00[:, 0] * a[:, position_index]
                + h10[:, 0] * self._dt * a[:, velocity_index]
                + h01[:, 0] * b[:, position_index]
                + h11[:, 0] * self._dt * b[:, velocity_index]
            )
        return out

    def measured(self, signal: str, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The true `signal` ("y" [m] or "theta" [rad]) at plant `times`, and what an instrument
        reports for it there: the model's sensor terms applied to the true signal on the
        plant's grid around the samples (so a latency term sees the motion either side),
        then interpolated to `times`. With sensor terms the plant computes
        `SENSOR_TERM_MARGIN_S` further ahead, so a generator change takes effect that late."""
        column = SIGNAL_COLUMNS[signal]
        times = np.asarray(times, dtype=float)
        true = self.states_at(times)[:, column]
        terms = self.model.sensor_terms
        if not terms or not len(times):
            return true, true
        with self._lock:
            oldest = max(0, self._latest - self._capacity + 1)
            first = max(math.floor((times.min() - SENSOR_TERM_MARGIN_S) / self._dt), oldest)
            last = math.ceil((times.max() + SENSOR_TERM_MARGIN_S) / self._dt)
            grid = np.arange(first, last + 1) * self._dt
            values = self.states_at(grid)[:, column]
        for term in terms:
            values = term.measure(signal, grid, values, self.model.term_values(term))
        return true, CubicSpline(grid, values)(times)

    def command_at(self, times: np.ndarray) -> np.ndarray:
        """The generator's output level (0/1) at plant `times`, computing ahead if needed."""
        times = np.asarray(times, dtype=float)
        with self._lock:
            if len(times) and times.max() > self._latest * self._dt:
                self.advance_to(times.max() + self._dt)
            return self._commanded.level_at(times)

    def truth(self, since: float | None = None) -> PlantTruth:
        """What happened, as kept; with `since`, the states only after that plant time (a
        recorder polling for new states need not copy the whole history each time)."""
        with self._lock:
            oldest = max(0, self._latest - self._capacity + 1)
            if since is not None:  # the first grid point strictly after `since`
                first = math.floor(since / self._dt)
                while first * self._dt <= since:  # floor may land one short in floats
                    first += 1
                oldest = max(oldest, first)
            index = np.arange(oldest, self._latest + 1)
            return PlantTruth(
                t=index * self._dt,
                states=self._ring[index % self._capacity].copy(),
                command_edges=(np.array(self._commanded.times), np.array(self._commanded.levels)),
                conduction_edges=(
                    np.array(self._conducting.times),
                    np.array(self._conducting.levels),
                ),
                drive_changes=list(self._drive_log),
                kicks=list(self._kicks),
                impact_times=np.array(self._sim.impact_times),
            )
