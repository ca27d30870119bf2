"""Equation error on filtered derivatives: a cheap, nearly convex first estimate of the
parameters of a driven session, before any simulation of the mechanics.

The current is not measured, but given the measured motion it is fixed: along the measured
y(t), ẏ(t) the circuit is integrated from i = 0 at each relay closing (exact for an ideal
relay: it was open before) with the model's own circuit and solenoid terms. That gives the
generalized force Q_y(t) every term predicts. The support's equation of motion must then
hold on the data:

    ΣM ÿ + Ds(θ) θ̈ + Dc(θ) θ̇² + σy sgn ẏ + F_stop = Q_y

with ÿ, θ̇, θ̈ from Savitzky–Golay derivatives. Both sides are passed through the same filter,
so the 100 Hz ripple of the force is compared like with like. The residual is linear in the
forces, so the least squares is smooth where multiple shooting from a poor start is not; a
grid over the mains phase (the cost is periodic in it) picks the basin.

The mains frequency of a session is rarely the nominal one: over the session the phase that
fits best then drifts, 2π·Δf per second. The same grid, scored half-second by half-second,
gives that local phase along the session; Δf is the peak of a periodogram of those phases
(`mains_drift`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numba import njit, types
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from rig.identify.evaluation import Point, map_windows
from rig.identify.fitting import ParameterVector
from rig.identify.study import Study
from rig.model import integrator as core
from rig.model.terms import TERM_FUNCTION_TYPE

SUBSTEP = 5e-4  # [s] RK4 step of the current between samples (L/R is a few ms)
FILTER_SPAN = 0.04  # [s] Savitzky–Golay window of the derivatives
# [s] stretches scored for the local mains phase. Seen modulo π every PHASE_CHUNK_S, a drift
# is unambiguous within ±1/(2·PHASE_CHUNK_S) Hz; searched within half that, beyond what a
# grid ever runs off nominal (±0.2 Hz).
PHASE_CHUNK_S = 0.5
MAX_DRIFT_HZ = 0.5
DRIFT_STEPS_PER_PEAK = 10  # the search's steps across the periodogram's peak
MIN_PHASE_CHUNKS = 3


@njit(types.float64(TERM_FUNCTION_TYPE, types.float64[::1], types.float64, types.float64,
                    types.float64[:, ::1], types.int64, types.float64, types.float64,
                    types.float64[::1], types.float64[::1]), cache=True, nogil=True)
def _didt_at(terms, p, start, span, states, k, t, current, x, out):
    """di/dt at time t inside [start, start + span], the states interpolated there."""
    a = (t - start) / span
    for j in range(4):
        x[j] = states[k, j] + a * (states[k + 1, j] - states[k, j])
    x[4] = current
    out[:] = 0.0
    terms(t, x, 1.0, p, out)
    return out[2] / out[3]


@njit(types.void(TERM_FUNCTION_TYPE, types.float64[::1], types.float64[::1],
                 types.float64[:, ::1], types.float64[::1], types.float64[::1]), cache=True,
      nogil=True)  # the sessions' equations run on a thread each
def _support_force(terms, p, t, states, relay, force):
    """Q_y along measured states (columns y, ẏ, θ, θ̇), the current integrated from 0 at
    each closing with RK4 substeps (states linear in between); `relay[k]` is the conduction
    over [t[k], t[k+1])."""
    n = t.shape[0]
    out = np.zeros(4)
    x = np.zeros(5)
    xm = np.zeros(5)
    current = 0.0
    for k in range(n):
        x[:4] = states[k]
        x[4] = current
        out[:] = 0.0
        terms(t[k], x, relay[k], p, out)
        force[k] = out[0]
        if k == n - 1:
            break
        if relay[k] < 0.5:
            current = 0.0
            continue
        span = t[k + 1] - t[k]
        steps = max(1, math.ceil(span / SUBSTEP))
        h = span / steps
        for s in range(steps):
            t0 = t[k] + s * h
            k1 = _didt_at(terms, p, t[k], span, states, k, t0, current, xm, out)
            k2 = _didt_at(terms, p, t[k], span, states, k, t0 + 0.5 * h, current + 0.5 * h * k1,
                          xm, out)
            k3 = _didt_at(terms, p, t[k], span, states, k, t0 + 0.5 * h, current + 0.5 * h * k2,
                          xm, out)
            k4 = _didt_at(terms, p, t[k], span, states, k, t0 + h, current + h * k3, xm, out)
            current += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0


def _derivatives(t: np.ndarray, v: np.ndarray, rate: float) -> tuple[np.ndarray, ...]:
    window = max(7, round(FILTER_SPAN * rate) | 1)
    dt = 1.0 / rate
    return tuple(savgol_filter(v, window, 3, deriv=d, delta=dt, mode="interp")
                 for d in range(3))


class SupportEquation:
    """The support's equation of motion evaluated on one run's data."""

    def __init__(self, study: Study, run_index: int, offsets: np.ndarray) -> None:
        run = study.runs[run_index]
        self.run_index = run_index
        laser = run.signals["displacement"]
        angle = run.signals["angle"]
        # A uniform grid at the decimated laser rate over the span both signals cover.
        rate = 1.0 / float(np.median(np.diff(laser.time)))
        lo, hi = max(laser.time[0], angle.time[0]), min(laser.time[-1], angle.time[-1])
        self.t = np.arange(lo, hi, 1.0 / rate)
        # y is kept from the laser's own zero; `residual` takes the offset.
        y = np.interp(self.t, laser.time, laser.value)
        theta = np.interp(self.t, angle.time, angle.value) - offsets[run_index, 0]
        self.y, self.ydot, self.yddot = _derivatives(self.t, y, rate)
        self.theta, self.thetadot, self.thetaddot = _derivatives(self.t, theta, rate)
        self.rate = rate
        self.states = np.ascontiguousarray(np.column_stack(
            [self.y, self.ydot, self.theta, self.thetadot]))
        self.study = study

    def residual(self, point: Point, offset: float) -> np.ndarray:
        """The equation error of the point's model with the laser's zero at `offset` [m]."""
        evaluator = self.study.evaluator
        edge_t, edge_l = evaluator.conduction(point)[self.run_index]
        model = evaluator.model_for(point.model, self.run_index, point.session(self.run_index))
        moved = self.states.copy()
        moved[:, 0] -= offset
        y = moved[:, 0]
        # Put every conduction edge on the grid so the current starts exactly there.
        grid = np.unique(np.concatenate([self.t, edge_t[(edge_t > self.t[0])
                                                        & (edge_t < self.t[-1])]]))
        states = np.ascontiguousarray(np.column_stack(
            [np.interp(grid, self.t, column) for column in moved.T]))
        relay = edge_l[np.maximum(np.searchsorted(edge_t, grid, side="right") - 1, 0)]
        force = np.empty(len(grid))
        _support_force(model.compiled_terms, model.term_vector, grid, states,
                       relay.astype(float), force)
        q_y = np.interp(self.t, grid, force)
        c = model.core_vector
        phi = c[core.PHI]
        ds = c[core.M1L1] * np.sin(self.theta + phi) + c[core.M2L2] * np.sin(self.theta - phi)
        dc = c[core.M1L1] * np.cos(self.theta + phi) + c[core.M2L2] * np.cos(self.theta - phi)
        penetration = y - c[core.STOP_Y]
        stop = np.where(penetration > 0, np.maximum(
            c[core.STOP_K] * penetration + c[core.STOP_C] * self.ydot, 0.0), 0.0)
        inertial = (c[core.SUM_M] * self.yddot + ds * self.thetaddot + dc * self.thetadot**2
                    + c[core.SIGMA_Y] * np.sign(self.ydot) + stop)
        window = max(7, round(FILTER_SPAN * self.rate) | 1)
        return inertial - savgol_filter(q_y, window, 3, mode="interp")


def initial_parameters(study: Study, point: Point, params: ParameterVector,
                       phases: int = 12, refined: int = 2,
                       sessions: Sequence[int] | None = None, zeros: bool = True) -> Point:
    """The point with its dynamics parameters and laser zeros set by equation error (every
    other value kept). Runs without both signals, or not among `sessions`, are skipped;
    nothing changes if none is left. `zeros` False: the laser zeros are kept as they are.
    The mains phase (each session's own): the cost on a grid of `phases` (1: from where it
    is), then least squares from the `refined` best of each session. A session's own mains
    frequency: first held, then moved by the drift of the local phase along the session at
    that estimate (`mains_drift`), then everything fitted again from there."""
    usable = [k for k, run in enumerate(study.runs)
              if {"angle", "displacement"} <= set(run.signals)
              and (sessions is None or k in sessions)]
    dynamic = [f for f in params.free if f.kind in ("dynamics", "relay")]
    if not usable or not dynamic:
        return point
    equations = [SupportEquation(study, k, point.offsets) for k in usable]
    sub = ParameterVector(dynamic, {})
    fixed_zeros = point.offsets[usable, 1]
    zero_values = fixed_zeros if zeros else fixed_zeros[:0]
    span = max(float(np.ptp(e.y)) for e in equations)
    lower = np.concatenate([[f.lower for f in dynamic], zero_values - span])
    upper = np.concatenate([[f.upper for f in dynamic], zero_values + span])
    scale = np.concatenate([[f.scale for f in dynamic],
                            np.full(len(zero_values), max(span, 1e-6))])

    def pieces(u: np.ndarray) -> list[np.ndarray]:
        x = u * scale
        moved = sub.apply(point, x[: len(dynamic)])
        study.evaluator.run_models(moved, usable)
        laser_zeros = x[len(dynamic):] if zeros else fixed_zeros
        return map_windows(lambda pair: pair[0].residual(moved, pair[1]),
                           list(zip(equations, laser_zeros, strict=True)))

    def residual(u: np.ndarray) -> np.ndarray:
        return np.concatenate(pieces(u))

    start = np.concatenate([sub.values(point), zero_values])
    # Where each usable session's own mains phase and frequency sit in x (its equation sees
    # only them).
    def index_of(name: str) -> dict[int, int]:
        return {f.run: j for j, f in enumerate(dynamic)
                if f.per_session and f.model_name == name and f.run in usable}

    phase_index, frequency_index = index_of("supply.phase"), index_of("supply.frequency")
    grid = np.linspace(-math.pi, math.pi, phases, endpoint=False)

    def scored(at: np.ndarray) -> list[list[np.ndarray]]:
        """Each grid phase's residual pieces, the other values at `at`."""
        out = []
        for phase in grid:
            s = at.copy()
            s[list(phase_index.values())] = phase
            out.append(pieces(s / scale))
        return out

    def solve(start: np.ndarray, active: np.ndarray, from_grid: bool) -> np.ndarray:
        """Least squares of the `active` entries from `start` (`from_grid`: from the
        `refined` best grid phases of each session)."""
        starts = [start]
        if from_grid:
            costs = np.array([[float(np.sum(piece**2)) for piece in r]
                              for r in scored(start)])
            ranked = {j: np.argsort(costs[:, usable.index(k)]) for k, j in phase_index.items()}
            starts = []
            for rank in range(refined):
                s = start.copy()
                for j, order in ranked.items():
                    s[j] = grid[order[rank]]
                starts.append(s)
        best, best_cost = start, math.inf
        for s in starts:
            u = np.clip(s, lower, upper) / scale

            def partial(v: np.ndarray, u: np.ndarray = u) -> np.ndarray:
                moved = u.copy()
                moved[active] = v
                return residual(moved)

            fit = least_squares(partial, u[active], x_scale="jac", max_nfev=40,
                                bounds=(lower[active] / scale[active],
                                        upper[active] / scale[active]))
            if fit.cost < best_cost:
                best, best_cost = u * scale, fit.cost
                best[active] = fit.x * scale[active]
        return best

    active = np.arange(len(start))
    on_grid = bool(phase_index) and phases > 1
    if frequency_index and on_grid:
        # The frequencies held at first: with the others near, the local phases are clear
        # enough to tell how far each session's mains is off, and where its phase starts.
        start = solve(start, np.setdiff1d(active, list(frequency_index.values())), True)
        residuals = scored(start)
        for k, j in frequency_index.items():
            if k in phase_index:
                e = usable.index(k)
                drift, start[phase_index[k]] = mains_drift(
                    equations[e].t, [r[e] for r in residuals], grid)
                start[j] += drift
        # Then the mains alone: the rest hardly moves, and the fits after refine it all.
        active = np.array([*phase_index.values(), *frequency_index.values()])
        on_grid = False
    best = solve(start, active, on_grid)
    for j in phase_index.values():
        best[j] = (best[j] + math.pi) % (2 * math.pi) - math.pi

    moved = ParameterVector(dynamic, params.ties).apply(point, best[: len(dynamic)])
    if not zeros:
        return moved
    offsets = moved.offsets.copy()
    offsets[usable, 1] = best[len(dynamic):]
    return replace(moved, offsets=offsets)


def mains_drift(t: np.ndarray, residuals: Sequence[np.ndarray], grid: np.ndarray
                ) -> tuple[float, float]:
    """How far the mains frequency is from the model's [Hz], and the mains phase at t = 0
    with that corrected, from one session's equation error at each mains phase of `grid`
    (`residuals`, on times `t`). In each PHASE_CHUNK_S stretch the phase that fits best, φ_j
    (the cost's π-periodic harmonic, so between grid points too), moves as φ0 + 2π·Δf·t: Δf
    is where S(Δf) = Σ w_j exp(2i(φ_j − 2π·Δf·t_j)) peaks, w_j how clearly stretch j prefers
    its phase (a periodogram of the local phases: no unwrapping, so a stretch that errs
    cannot throw the rest off), and φ0 = arg S / 2. (0, the grid's best phase) when too few
    stretches tell."""
    chunk = ((t - t[0]) // PHASE_CHUNK_S).astype(np.int64)
    count = int(chunk[-1]) + 1
    if count < MIN_PHASE_CHUNKS:
        return 0.0, float(grid[np.argmin([float(np.sum(r**2)) for r in residuals])])
    costs = np.array([np.bincount(chunk, weights=r**2, minlength=count) for r in residuals])
    # The minimum of c0 + a cos 2φ + b sin 2φ is where exp(2iφ) = −(a + ib)/|a + ib|.
    harmonic = -(costs.T @ np.exp(2j * grid))
    centres = np.bincount(chunk, weights=t, minlength=count) / np.bincount(chunk,
                                                                          minlength=count)

    def periodogram(drifts: np.ndarray) -> np.ndarray:
        return np.exp(-4j * math.pi * np.outer(drifts, centres)) @ harmonic

    span = centres[-1] - centres[0]
    drifts = np.arange(-MAX_DRIFT_HZ, MAX_DRIFT_HZ, 1.0 / (DRIFT_STEPS_PER_PEAK * 2 * span))
    power = np.abs(periodogram(drifts))
    peak = int(np.argmax(power))
    drift = float(drifts[peak])
    if 0 < peak < len(drifts) - 1:  # between grid points: the parabola through three
        left, middle, right = power[peak - 1 : peak + 2]
        drift += 0.5 * (left - right) / (left - 2 * middle + right) * (drifts[1] - drifts[0])
    return drift, float(0.5 * np.angle(periodogram(np.array([drift]))[0]))
