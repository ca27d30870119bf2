"""Running the model: `Simulation` advances incrementally (what the twins' plant needs) and
`simulate` runs a whole switching waveform with its exact edges (what everything else needs)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from rig.model import integrator as kernel
from rig.model.rig_model import RigModel

STATE_NAMES = ("y", "ydot", "theta", "thetadot", "current")


class SwitchingInput(Protocol):
    """Anything that yields exact relay edges: (times, levels), first entry the level at
    t_start, then one entry per change (rig.waveforms.SwitchingWaveform does)."""

    def edges(self, t_end: float, t_start: float = 0.0) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass
class Tolerances:
    rtol: float = 1e-8
    atol: float = 1e-9
    max_step: float = 1e-2  # [s]; error control, not this cap, sets the step at 50 Hz mains


class Simulation:
    """An incrementally advanced simulation with the relay under outside control."""

    def __init__(
        self,
        model: RigModel,
        initial: np.ndarray | None = None,
        t0: float = 0.0,
        tolerances: Tolerances | None = None,
    ) -> None:
        self.model = model
        self.tolerances = tolerances or Tolerances()
        self._core = model.core_vector
        self._p = model.term_vector
        self._terms = model.compiled_terms
        self.state = np.array(model.rest_state() if initial is None else initial, dtype=float)
        if self.state.shape != (5,):
            raise ValueError("initial state must be (y, ydot, theta, thetadot, current)")
        self.time = float(t0)
        self.relay_on = False
        self.state[4] = 0.0
        self._modes = np.zeros(3, dtype=np.int64)
        self._h = 1e-4
        self.stats = np.zeros(5, dtype=np.int64)
        self._impact_buffer = np.zeros(4096)
        self.impact_times: list[float] = []
        self._reset_modes()

    def _reset_modes(self) -> None:
        kernel.initial_modes(
            self._terms,
            self._core,
            self._p,
            self.time,
            self.state,
            1.0 if self.relay_on else 0.0,
            self._modes,
        )

    def set_relay(self, on: bool) -> None:
        """Switch the relay at the current time; opening it drops the current to 0."""
        if on == self.relay_on:
            return
        self.relay_on = on
        self.state[4] = 0.0
        self._h = min(self._h, 1e-4)

    def set_values(self, model: RigModel) -> None:
        """Go on with `model`'s parameter values from the current time (a supply turned
        mid-run); `model` must have the same terms, only values may differ."""
        if [term.name for term in model.terms] != [term.name for term in self.model.terms]:
            raise ValueError("set_values takes a model with the same terms, other values")
        self.model = model
        self._core = model.core_vector
        self._p = model.term_vector
        self._reset_modes()

    def reset_state(self, state: np.ndarray) -> None:
        """Go on from `state` at the current time, the relay open (a rig put back by hand)."""
        self.state = np.array(state, dtype=float)
        self.relay_on = False
        self.state[4] = 0.0
        self._h = min(self._h, 1e-4)
        self._reset_modes()

    def kick(self, delta_theta_dot: float) -> None:
        """A flick of the hand: add to θ̇ instantly."""
        self.state[3] += delta_theta_dot
        self._reset_modes()

    def advance(self, t_end: float, sample_times: np.ndarray | None = None) -> np.ndarray:
        """Integrate to t_end; return the states at `sample_times` (within [time, t_end])."""
        times = np.ascontiguousarray(
            np.zeros(0) if sample_times is None else sample_times, dtype=float
        )
        if len(times) and (times[0] < self.time - 1e-12 or times[-1] > t_end + 1e-12):
            raise ValueError("sample times must lie within [current time, t_end]")
        samples = np.full((len(times), 5), np.nan)
        if t_end < self.time:
            raise ValueError(f"cannot advance backwards from {self.time} to {t_end}")
        tol = self.tolerances
        # Per-call counters: the kernel writes impact times from index 0 of the buffer.
        counters = np.zeros_like(self.stats)
        self._h = kernel.integrate_segment(
            self._terms,
            self._core,
            self._p,
            self.state,
            self._modes,
            self.time,
            t_end,
            1.0 if self.relay_on else 0.0,
            times,
            samples,
            0,
            self._h,
            tol.rtol,
            tol.atol,
            tol.max_step,
            counters,
            self._impact_buffer,
        )
        started = int(counters[kernel.STAT_IMPACTS])
        if started > len(self._impact_buffer):
            raise RuntimeError(
                f"{started} impacts in one segment: more than the {len(self._impact_buffer)} "
                "times the simulator records; advance in shorter segments"
            )
        self.impact_times.extend(self._impact_buffer[:started].tolist())
        self.stats += counters
        self.time = float(t_end)
        return samples


@dataclass
class SimulationResult:
    t: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    theta: np.ndarray
    thetadot: np.ndarray
    current: np.ndarray
    relay: np.ndarray  # conduction state on the sample grid (0/1)
    edge_times: np.ndarray  # exact conduction edges used
    edge_levels: np.ndarray
    impact_times: np.ndarray
    stats: dict[str, int] = field(default_factory=dict)

    def states(self) -> np.ndarray:
        return np.column_stack([self.y, self.ydot, self.theta, self.thetadot, self.current])

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {
            name: getattr(self, name)
            for name in (
                "t",
                "y",
                "ydot",
                "theta",
                "thetadot",
                "current",
                "relay",
                "edge_times",
                "edge_levels",
                "impact_times",
            )
        }


def conduction_edges(
    model: RigModel, switching: SwitchingInput, duration: float, t_start: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """The commanded edges passed through the model's relay terms."""
    times, levels = switching.edges(duration, t_start)
    times, levels = np.asarray(times, float), np.asarray(levels, np.int64)
    for term in model.relay_terms:
        times, levels = term.transform(times, levels, model.term_values(term))
    return times, levels


def simulate(
    model: RigModel,
    switching: SwitchingInput | None,
    duration: float,
    sample_rate: float = 1000.0,
    initial: np.ndarray | None = None,
    flick: float = 0.0,
    tolerances: Tolerances | None = None,
    sample_times: np.ndarray | None = None,
) -> SimulationResult:
    """Simulate `duration` seconds from `initial` (default: hanging at rest) with θ̇ raised
    by `flick` [rad/s] at t = 0, the relay following `switching` edge by edge."""
    if duration <= 0:
        raise ValueError("duration must be positive")
    if sample_times is None:
        # Not past `duration` (a rounded count would sample beyond the end: NaN).
        count = math.floor(duration * sample_rate * (1 + 1e-12))
        sample_times = np.arange(count + 1) / sample_rate
    sample_times = np.ascontiguousarray(sample_times, dtype=float)
    if switching is None:
        edge_times, edge_levels = np.array([0.0]), np.array([0])
    else:
        edge_times, edge_levels = conduction_edges(model, switching, duration)
    state = np.array(model.rest_state() if initial is None else initial, dtype=float)
    state[3] += flick
    samples, stats, impacts = integrate_through_edges(
        model, state, edge_times, edge_levels, duration, sample_times, tolerances,
        impact_capacity=max(4096, int(duration * 200)))
    relay = edge_levels[np.searchsorted(edge_times, sample_times, side="right") - 1]
    return SimulationResult(
        sample_times,
        *samples.T,
        relay.astype(np.uint8),
        edge_times,
        edge_levels,
        impacts,
        {
            name: int(stats[i])
            for i, name in enumerate(("steps", "rejected", "events", "impacts", "rhs_evaluations"))
        },
    )


def integrate_through_edges(
    model: RigModel,
    state: np.ndarray,
    edge_times: np.ndarray,
    edge_levels: np.ndarray,
    t_end: float,
    sample_times: np.ndarray,
    tolerances: Tolerances | None = None,
    impact_capacity: int = 4096,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States at `sample_times` (rows y, ẏ, θ, θ̇, i) integrated from `state` at
    edge_times[0] to `t_end` through the relay edges (level after each edge in
    `edge_levels`), in one call of the integrator's edge loop; the solver's counters and the
    impact times. The current starts at 0 when the relay starts open."""
    tol = tolerances or Tolerances()
    state = np.array(state, dtype=float)
    if not edge_levels[0]:
        state[4] = 0.0
    modes = np.zeros(3, dtype=np.int64)
    terms, core, p = model.compiled_terms, model.core_vector, model.term_vector
    kernel.initial_modes(terms, core, p, float(edge_times[0]), state, float(edge_levels[0]),
                         modes)
    sample_times = np.ascontiguousarray(sample_times, dtype=float)
    samples = np.full((len(sample_times), 5), np.nan)
    stats = np.zeros(5, dtype=np.int64)
    impact_buffer = np.zeros(impact_capacity)
    kernel.integrate_edges(
        terms,
        core,
        p,
        state,
        modes,
        np.ascontiguousarray(edge_times, dtype=float),
        np.ascontiguousarray(edge_levels, dtype=np.int64),
        float(t_end),
        sample_times,
        samples,
        1e-4,
        tol.rtol,
        tol.atol,
        tol.max_step,
        stats,
        impact_buffer,
    )
    n_impacts = int(stats[kernel.STAT_IMPACTS])
    if n_impacts > impact_capacity:
        raise RuntimeError(f"{n_impacts} impacts: more than the simulator records")
    return samples, stats, impact_buffer[:n_impacts].copy()
