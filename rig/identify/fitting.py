"""Grey-box fitting by multiple shooting: global parameters (model values, sensor offsets)
shared by all windows, one initial state per window, least squares over every window's
residual at once (`solver.levenberg_marquardt`), and the covariance of the global parameters
with the initial states profiled out.

Derivatives are finite differences of whole simulations: one pass over the windows per
dynamics or relay parameter, one per state component (all windows are perturbed together,
since a window's residual depends only on its own initial state), none for sensor parameters
(they only re-measure the simulated states) and none for offsets (their column is 1/σ)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from rig.identify.evaluation import OFFSET_COLUMN, Evaluator, Point, map_windows
from rig.identify.solver import (
    Blocks,
    Bounds,
    Covariance,
    covariance,
    levenberg_marquardt,
    profiled_columns,
)
from rig.model import RigModel
from rig.model.terms import RelayTerm, SensorTerm

# Finite-difference steps of the initial state (y [m], ẏ [m/s], θ [rad], θ̇ [rad/s]): large
# against the integrator's tolerance, small against the motion.
STATE_STEPS = np.array([1e-6, 1e-5, 1e-4, 1e-3, 0.0])
RELATIVE_STEP = 1e-3


@dataclass(frozen=True)
class FreeParameter:
    name: str  # qualified model name, "<model name>[<session>]" or "offset.<signal>[<session>]"
    kind: str  # "dynamics", "relay", "sensor" or "offset"
    unit: str
    lower: float
    upper: float
    scale: float  # typical magnitude: sets the finite-difference step
    periodic: bool = False
    run: int = -1  # offsets and a session's own values: the session
    signal: str = ""  # offsets: the signal
    step: float = 0.0  # the finite-difference step when a relative one would be too coarse

    @property
    def per_session(self) -> bool:
        """A model value that is each session's own (`Point.sessions`)."""
        return self.run >= 0 and self.kind != "offset"

    @property
    def model_name(self) -> str:
        return self.name.split("[", 1)[0] if self.per_session else self.name


def model_parameter(model: RigModel, name: str, scale: float | None = None,
                    session: tuple[int, str] | None = None, step: float = 0.0
                    ) -> FreeParameter:
    """A model value to fit; `session` (run index, name): that session's own value; `step`:
    its finite-difference step (0: relative to its size)."""
    table = model.parameters
    if name not in table:
        raise KeyError(f"unknown model parameter {name!r}; known: {sorted(table)}")
    parameter = table[name]
    kind = "dynamics"
    term_name = name.split(".", 1)[0]
    for term in model.terms:
        if term.name == term_name:
            kind = ("relay" if isinstance(term, RelayTerm)
                    else "sensor" if isinstance(term, SensorTerm) else "dynamics")
    value = abs(model.values[name])
    if scale is None:
        scale = value if value > 0 else max(abs(parameter.default), 1e-3 * max(
            abs(parameter.upper), abs(parameter.lower), 1e-12))
    periodic = parameter.unit == "rad" and math.isclose(parameter.upper - parameter.lower,
                                                        2 * math.pi)
    if session is not None and kind == "sensor":
        raise ValueError(f"{name} re-measures the simulation: it cannot be a session's own")
    run, label = (session[0], f"{name}[{session[1]}]") if session is not None else (-1, name)
    return FreeParameter(label, kind, parameter.unit, parameter.lower, parameter.upper,
                         float(scale), periodic, run=run, step=step)


def offset_parameter(run: int, run_name: str, signal: str, scale: float) -> FreeParameter:
    unit = "rad" if signal == "angle" else "m"
    return FreeParameter(f"offset.{signal}[{run_name}]", "offset", unit, -math.inf, math.inf,
                         scale, run=run, signal=signal)


class ParameterVector:
    """Maps a vector of free values onto a Point (model values, with ties, the sessions' own
    values and offsets)."""

    def __init__(self, free: Sequence[FreeParameter], ties: Mapping[str, str]) -> None:
        self.free = tuple(free)
        self.ties = dict(ties)
        names = [f.name for f in self.free]
        if len(set(names)) != len(names):
            raise ValueError(f"a parameter is listed twice among {names}")

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.free]

    def values(self, point: Point) -> np.ndarray:
        def value(f: FreeParameter) -> float:
            if f.kind == "offset":
                return point.offsets[f.run, OFFSET_COLUMN[f.signal]]
            if f.per_session:
                return point.session(f.run).get(f.model_name, point.model.values[f.model_name])
            return point.model.values[f.name]

        return np.array([value(f) for f in self.free], dtype=float)

    def apply(self, point: Point, x: np.ndarray) -> Point:
        # Periodic parameters (a phase) wrap into their interval: a step across ±π is fine.
        x = np.where([f.periodic for f in self.free], self.bounds().apply(x), x)
        updates = {f.name: float(v) for f, v in zip(self.free, x, strict=True)
                   if f.kind != "offset" and not f.per_session}
        model = point.model
        if updates:
            merged = {**model.values, **updates}
            ties = {k: merged[s] for k, s in self.ties.items() if k in model.values}
            model = model.with_values({**updates, **ties})
        sessions = point.sessions
        if any(f.per_session for f in self.free):
            own = [dict(point.session(k)) for k in range(len(point.offsets))]
            for f, v in zip(self.free, x, strict=True):
                if f.per_session:
                    own[f.run][f.model_name] = float(v)
            sessions = tuple(own)
        offsets = point.offsets
        if any(f.kind == "offset" for f in self.free):
            offsets = offsets.copy()
            for f, v in zip(self.free, x, strict=True):
                if f.kind == "offset":
                    offsets[f.run, OFFSET_COLUMN[f.signal]] = v
        return replace(point, model=model, offsets=offsets, sessions=sessions)

    def bounds(self) -> Bounds:
        return Bounds(np.array([f.lower for f in self.free]),
                      np.array([f.upper for f in self.free]),
                      np.array([f.periodic for f in self.free]))

    def with_extra(self, extra: Sequence[FreeParameter]) -> ParameterVector:
        known = set(self.names)
        return ParameterVector([*self.free, *(f for f in extra if f.name not in known)],
                               self.ties)


@dataclass
class FitResult:
    point: Point
    params: ParameterVector
    x: np.ndarray
    covariance: Covariance
    which: list[int]  # windows fitted
    residuals: list[np.ndarray]  # weighted, per fitted window
    blocks: Blocks
    iterations: int
    converged: bool
    message: str
    lags: list[int] = field(default_factory=list)
    # What the switching edges' own timing uncertainty adds (`edge_timing_covariance`).
    timing: np.ndarray | None = None

    @property
    def cost(self) -> float:
        return 0.5 * float(sum(np.dot(r, r) for r in self.residuals))

    @property
    def stderr(self) -> np.ndarray:
        """The larger of the sandwich (HAC) and the white-noise standard errors: a Bartlett
        estimate can come out below the white one by chance, never more honest for it."""
        sandwich = np.diag(self.covariance.matrix)
        white = np.diag(self.covariance.naive)
        timing = np.diag(self.timing) if self.timing is not None else 0.0
        return np.sqrt(np.maximum(np.maximum(sandwich, white), 0.0) + timing)

    @property
    def residual_count(self) -> int:
        return int(sum(len(r) for r in self.residuals))

    def table(self) -> dict[str, dict[str, float | str]]:
        naive = np.sqrt(np.maximum(np.diag(self.covariance.naive), 0.0))
        sandwich = np.sqrt(np.maximum(np.diag(self.covariance.matrix), 0.0))
        timing = (np.sqrt(np.maximum(np.diag(self.timing), 0.0)) if self.timing is not None
                  else np.zeros(len(self.x)))
        return {f.name: {"value": float(v), "stderr": float(s), "stderr_white": float(n),
                         "stderr_sandwich": float(h), "stderr_edge_timing": float(e),
                         "unit": f.unit}
                for f, v, s, n, h, e in zip(self.params.free, self.x, self.stderr, naive,
                                            sandwich, timing, strict=True)}


def integrated_lags(pieces: Sequence[np.ndarray], max_lag: int = 400) -> int:
    """Bartlett lag window for a signal's residual: twice the lag at which its pooled
    autocorrelation first falls inside the white-noise band, at least 2."""
    total = sum(len(p) for p in pieces)
    if total < 4:
        return 2
    band = 2.0 / math.sqrt(total)
    variance = sum(float(np.dot(p, p)) for p in pieces) / total
    if variance <= 0:
        return 2
    for lag in range(1, max_lag + 1):
        num = sum(float(np.dot(p[lag:], p[:-lag])) for p in pieces if len(p) > lag)
        if num / (total * variance) < band:
            return max(2, 2 * lag)
    return 2 * max_lag


class Problem:
    """Fits a Point's free parameters and window states to the data of chosen windows."""

    def __init__(self, evaluator: Evaluator, state_indices: Sequence[int]) -> None:
        self.evaluator = evaluator
        self.state_indices = tuple(state_indices)

    # ------------------------------------------------------------------ linearisation
    def _columns_global(self, point: Point, params: ParameterVector, x: np.ndarray,
                        which: Sequence[int], residuals: list[np.ndarray],
                        raw: list[np.ndarray]) -> list[np.ndarray]:
        ev = self.evaluator
        columns = [np.zeros((len(r), len(params.free))) for r in residuals]
        for j, free in enumerate(params.free):
            if free.kind == "offset":
                for k, w in enumerate(which):
                    window = ev.windows[w]
                    if window.run != free.run:
                        continue
                    position = ev.signals.index(free.signal)
                    lo, hi = ev.segments(window)[position]
                    columns[k][lo:hi, j] = 1.0 / ev.sigma[free.signal]
                continue
            h = free.step or RELATIVE_STEP * max(abs(x[j]), free.scale)
            if x[j] + h > free.upper and not free.periodic:
                h = -h
            shifted = x.copy()
            shifted[j] += h
            moved = params.apply(point, shifted)
            # A session's own value moves only that session's windows.
            rows = [k for k, w in enumerate(which)
                    if not free.per_session or ev.windows[w].run == free.run]
            if free.kind == "sensor":
                trial = ev.residuals(moved, which, raw=raw)
            else:
                trial = ev.residuals(moved, [which[k] for k in rows])
            if trial is None:
                continue
            for k, r1 in zip(rows, trial, strict=True):
                columns[k][:, j] = (r1 - residuals[k]) / h
        return columns

    def _columns_states(self, point: Point, which: Sequence[int],
                        residuals: list[np.ndarray]) -> list[np.ndarray]:
        ev = self.evaluator
        columns = [np.zeros((len(r), len(self.state_indices))) for r in residuals]
        for j, index in enumerate(self.state_indices):
            states = point.states.copy()
            states[list(which), index] += STATE_STEPS[index]
            trial = ev.residuals(point.with_states(states), which)
            if trial is None:
                continue
            for k, (r0, r1) in enumerate(zip(residuals, trial, strict=True)):
                columns[k][:, j] = (r1 - r0) / STATE_STEPS[index]
        return columns

    # ------------------------------------------------------------------ fitting
    def _closures(self, point: Point, params: ParameterVector, which: list[int]):
        ev = self.evaluator
        cache: dict[str, object] = {}

        def assemble(x: np.ndarray, states_block: np.ndarray) -> Point:
            states = point.states.copy()
            states[np.ix_(which, self.state_indices)] = states_block
            return params.apply(point, x).with_states(states)

        def evaluate(x: np.ndarray, states_block: np.ndarray) -> list[np.ndarray] | None:
            trial = assemble(x, states_block)
            raw = ev.simulate(trial, which)
            if raw is None:
                return None
            residuals = ev.residuals(trial, which, raw=raw)
            cache.update(x=x.copy(), states=states_block.copy(), raw=raw)
            return residuals

        def linearise(x: np.ndarray, states_block: np.ndarray,
                      residuals: list[np.ndarray]) -> Blocks:
            trial = assemble(x, states_block)
            same = ("x" in cache and np.array_equal(cache["x"], x)
                    and np.array_equal(cache["states"], states_block))
            raw = cache["raw"] if same else ev.simulate(trial, which)
            a = self._columns_global(trial, params, x, which, residuals, raw)  # type: ignore
            b = self._columns_states(trial, which, residuals)
            return Blocks(list(residuals), a, b, [ev.segments(ev.windows[w]) for w in which])

        return assemble, evaluate, linearise

    def fit(self, point: Point, params: ParameterVector, which: Sequence[int],
            max_iterations: int = 40,
            on_iteration: Callable[[int, float], None] | None = None) -> FitResult:
        which = list(which)
        assemble, evaluate, linearise = self._closures(point, params, which)
        x0 = params.values(point)
        states0 = point.states[np.ix_(which, self.state_indices)]
        result = levenberg_marquardt(evaluate, linearise, x0, states0, params.bounds(),
                                     max_iterations=max_iterations, on_iteration=on_iteration)
        final = assemble(result.x, result.states)
        blocks = result.blocks
        lags = [integrated_lags([r[lo:hi] for r, segs in zip(blocks.r, blocks.segments,
                                                               strict=True)
                                 for lo, hi in [segs[k]]])
                for k in range(len(self.evaluator.signals))]
        dof = sum(len(r) for r in blocks.r) - len(params.free) - len(which) * len(
            self.state_indices)
        cov = covariance(blocks, lags, dof)
        timing = edge_timing_covariance(self.evaluator, final, which, blocks)
        return FitResult(final, params, result.x, cov, which, list(blocks.r), blocks,
                         result.iterations, result.converged, result.message, lags, timing)

    def fit_states(self, point: Point, which: Sequence[int],
                   max_iterations: int = 30) -> tuple[Point, list[np.ndarray]]:
        """Only the initial states of windows `which`, the parameters held (for held-out
        data, whose windows need initial states, which are nuisance, not knowledge; and to
        start a fit from states that already match). Each window is its own small problem,
        so one window far off does not slow the others."""
        empty = ParameterVector([], {})

        def one(w: int) -> FitResult:
            return self.fit(point, empty, [w], max_iterations)

        which = list(which)
        results = map_windows(one, which)
        states = point.states.copy()
        for w, result in zip(which, results, strict=True):
            states[w] = result.point.states[w]
        return point.with_states(states), [result.residuals[0] for result in results]


EDGE_SHIFT_S = 2e-5  # [s] finite-difference shift of the edges: far above the integrator's
# timing error, far below a mains period


def edge_timing_covariance(evaluator: Evaluator, point: Point, which: Sequence[int],
                           blocks: Blocks) -> np.ndarray | None:
    """Covariance the switching edges' timing adds to the fitted global parameters.

    Edges snapped to the generator's lattice are known only as well as the lattice's origin
    t0 and spacing Δ (`measured.EdgeTiming`), and an error there moves every closing of a
    session together: it does not average out, and a fit that takes the edges as exact
    under-reports the uncertainty of whatever the closings' timing touches (a relay delay,
    the mains phase, the pull). To first order the fitted x moves by S = −H⁻¹ Ãᵀ C under an
    edge change, with C the residual's sensitivity to t0 and Δ (finite differences of the
    windows) and Ã, H the profiled Jacobian and information of the fit, so the extra
    covariance is Σ_runs S Cov(t0, Δ) Sᵀ."""
    tilde = profiled_columns(blocks)
    if not tilde or tilde[0].shape[1] == 0:
        return None
    timed = [k for k, run in enumerate(evaluator.runs) if run.edge_timing is not None
             and any(evaluator.windows[w].run == k for w in which)]
    if not timed:
        return None
    information = sum(t.T @ t for t in tilde)
    inverse = np.linalg.pinv(information)
    total = np.zeros_like(information)
    for k in timed:
        run = evaluator.runs[k]
        timing = run.edge_timing
        assert timing is not None
        steps = max(float(timing.steps[-1]), 1.0)
        sensitivity = np.zeros((information.shape[0], 2))
        for column, (origin, spacing, h) in enumerate(((EDGE_SHIFT_S, 0.0, EDGE_SHIFT_S),
                                                       (0.0, EDGE_SHIFT_S / steps,
                                                        EDGE_SHIFT_S / steps))):
            runs = list(evaluator.runs)
            runs[k] = replace(run, edge_times=timing.shifted(run.edge_times, origin, spacing))
            moved = evaluator.derived(runs=runs).residuals(point, which)
            if moved is None:
                return None
            for t, r0, r1 in zip(tilde, blocks.r, moved, strict=True):
                sensitivity[:, column] -= t.T @ ((r1 - r0) / h)
        sensitivity = inverse @ sensitivity
        total += sensitivity @ timing.covariance @ sensitivity.T
    return total
