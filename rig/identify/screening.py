"""Ranking candidate effects without refitting each one: a linearised score test.

At the current fit (residual r, Jacobian J = [A B] of the fitted parameters and window
states) each candidate's strength parameters get sensitivity columns C = ∂r/∂φ at φ = null
(finite differences sized so the residual moves by a fraction of its noise). Projected off
J's span (Frisch–Waugh: first each window's states, then the global parameters), C̃ says what
the candidate can explain that the fitted model cannot already absorb by re-tuning. Then:

- one bounded Gauss–Newton step φ̂ = argmin ‖r + C̃φ‖ within the parameter's bounds gives the
  explained sum of squares ΔSS = ‖r‖² − ‖r + C̃φ̂‖²: the ranking;
- the score along that direction u = C̃φ̂, T = (uᵀr)² / Var(uᵀr), with Var from the same
  Newey–West long-run estimate as the fit's covariance (so correlated residuals do not make
  noise look significant), is χ² with as many degrees of freedom as strength parameters;
  Bonferroni over all the (effect, shape) combinations tried.

Shape parameters (a stop's position, a Stribeck velocity) are tried on the effect's grid;
structural effects (no strength parameter) get one column, "switched on minus off", with
φ ∈ [0, 1]. The generic dictionary is screened by forward selection: features are added one
at a time while each adds significantly, at most `generic_max_features`."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import lsq_linear
from scipy.stats import chi2

from rig.identify.effects import Effect, is_dynamics, is_sensor
from rig.identify.evaluation import Point
from rig.identify.fitting import FitResult
from rig.identify.solver import Blocks, _inverse, bartlett_long_run
from rig.identify.study import Study

TARGET_CHANGE = 0.3  # largest residual change of a sensitivity step [noise floors]


@dataclass
class Candidate:
    effect: Effect
    strength: tuple[str, ...]  # strength parameters turned on (generic: selected features)
    shapes: dict[str, float]
    step: dict[str, float]  # one-step estimate of the strength parameters
    explained: float  # ΔSS of the weighted residual
    statistic: float
    dof: int
    p_value: float
    tests: int = 1  # (effect, shape) combinations this one was chosen among
    significant: bool = False
    note: str = ""

    def summary(self) -> dict[str, object]:
        return {"effect": self.effect.name, "category": self.effect.category,
                "explained_ss": self.explained, "score_statistic": self.statistic,
                "dof": self.dof, "p_value": self.p_value, "significant": self.significant,
                "shapes": self.shapes, "one_step": self.step, "note": self.note}


@dataclass
class Projector:
    """Projects columns off the span of a fit's Jacobian, window by window."""

    blocks: Blocks
    lags: list[int]
    _profiled: list[np.ndarray] = field(default_factory=list)
    _global_inverse: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._b_inverse = [_inverse(b.T @ b) if b.shape[1] else None for b in self.blocks.B]
        self._profiled = [self._off_states(k, a) for k, a in enumerate(self.blocks.A)]
        p = self.blocks.A[0].shape[1]
        if p:
            self._global_inverse = _inverse(sum(t.T @ t for t in self._profiled))

    def _off_states(self, k: int, columns: np.ndarray) -> np.ndarray:
        b, inverse = self.blocks.B[k], self._b_inverse[k]
        return columns if inverse is None else columns - b @ (inverse @ (b.T @ columns))

    def project(self, columns: list[np.ndarray]) -> list[np.ndarray]:
        off = [self._off_states(k, c) for k, c in enumerate(columns)]
        if self._global_inverse is None:
            return off
        coupling = sum(t.T @ c for t, c in zip(self._profiled, off, strict=True))
        weights = self._global_inverse @ coupling
        return [c - t @ weights for t, c in zip(self._profiled, off, strict=True)]

    def score_variance(self, direction: list[np.ndarray], residual: list[np.ndarray]) -> float:
        total = 0.0
        for u, r, segments in zip(direction, residual, self.blocks.segments, strict=True):
            for k, (lo, hi) in enumerate(segments):
                if hi > lo:
                    total += float(bartlett_long_run((u[lo:hi] * r[lo:hi])[:, None],
                                                     self.lags[k])[0, 0])
        return total


class Screen:
    """Sensitivities of candidate effects at one fit."""

    def __init__(self, study: Study, fit: FitResult) -> None:
        self.study = study
        self.fit = fit
        self.point = replace(fit.point, model=study.superset_of(fit.point.model))
        self.which = fit.which
        self.residual = fit.residuals
        self.projector = Projector(fit.blocks, fit.lags)
        self.raw = study.evaluator.simulate(self.point, self.which)
        self.passes = 0

    # ------------------------------------------------------------------ columns
    def _point_with(self, effect: Effect, values: dict[str, float]) -> Point:
        model = self.point.model
        if is_dynamics(effect):
            model = model.with_values({effect.qualified(k): v for k, v in values.items()})
        else:
            model = effect.apply(model, values)
        return replace(self.point, model=model)

    def _residual_with(self, effect: Effect, values: dict[str, float]) -> list[np.ndarray]:
        point = self._point_with(effect, values)
        ev = self.study.evaluator
        self.passes += 1
        raw = self.raw if is_sensor(effect) else None
        out = ev.residuals(point, self.which, raw=raw)
        if out is None:
            raise FloatingPointError(f"{effect.name} at {values} cannot be simulated")
        return out

    def _difference(self, trial: list[np.ndarray]) -> list[np.ndarray]:
        return [t - r for t, r in zip(trial, self.residual, strict=True)]

    def column(self, effect: Effect, base: dict[str, float], name: str) -> list[np.ndarray]:
        """∂r/∂(name) at `base` (the null), by a step sized from a trial step so the residual
        moves by about TARGET_CHANGE noise floors. Zero where the effect cannot act on these
        data (a stop the motion never reaches)."""
        parameter = effect.parameter(name)
        start = base[name]
        room_up, room_down = parameter.upper - start, start - parameter.lower
        step = abs(effect.probe.get(name) or 1e-6 * max(abs(parameter.upper), 1e-12))
        difference = [np.zeros_like(r) for r in self.residual]
        for _ in range(4):
            step = min(abs(step), 0.5 * room_up) if room_up > 0 else -min(abs(step),
                                                                          0.5 * room_down)
            difference = self._difference(self._residual_with(effect, {**base,
                                                                       name: start + step}))
            change = max(float(np.max(np.abs(d))) for d in difference)
            if change == 0.0:
                step *= 1e3
                continue
            if 0.03 * TARGET_CHANGE <= change <= 3 * TARGET_CHANGE:
                break
            step *= TARGET_CHANGE / change
        return [d / step for d in difference]

    # ------------------------------------------------------------------ statistics
    @staticmethod
    def _flatten(per_window: list[np.ndarray]) -> np.ndarray:
        return np.vstack(per_window)

    def _unflatten(self, vector: np.ndarray) -> list[np.ndarray]:
        sizes = np.cumsum([len(r) for r in self.residual])[:-1]
        return np.split(vector, sizes)

    def _test(self, projected: list[list[np.ndarray]], lower: np.ndarray, upper: np.ndarray,
              residual: list[np.ndarray] | None = None) -> tuple[np.ndarray, float, float]:
        """(one step φ̂, ΔSS, score statistic) for projected columns (per-window matrices)
        within bounds (on φ, the change of each strength parameter)."""
        residual = self.residual if residual is None else residual
        r = np.concatenate(residual)
        c = self._flatten(projected)
        norms = np.linalg.norm(c, axis=0)
        usable = norms > 0
        if not usable.any():
            return np.zeros(c.shape[1]), 0.0, 0.0
        scaled = c[:, usable] / norms[usable]
        solution = lsq_linear(scaled, -r, bounds=(lower[usable] * norms[usable],
                                                  upper[usable] * norms[usable]))
        phi = np.zeros(c.shape[1])
        phi[usable] = solution.x / norms[usable]
        fitted = c @ phi
        explained = float(np.dot(r, r) - np.dot(r + fitted, r + fitted))
        # The score's variance from what is left once the candidate is in (a Wald-type
        # test): the candidate's own signature would otherwise inflate it.
        left = [a + b for a, b in zip(residual, self._unflatten(fitted), strict=True)]
        variance = self.projector.score_variance(self._unflatten(fitted), left)
        statistic = float(np.dot(fitted, r) ** 2 / variance) if variance > 0 else 0.0
        return phi, max(explained, 0.0), statistic

    # ------------------------------------------------------------------ candidates
    def physical(self, effect: Effect) -> Candidate:
        """The best shape of a library effect and its linearised explanatory power."""
        ranges = self.study.ranges
        grid = effect.shape_grid(ranges)
        combos = [dict(zip(grid, values, strict=True)) for values in
                  itertools.product(*grid.values())] or [{}]
        strength = tuple(effect.null)
        best: Candidate | None = None
        for shapes in combos:
            base = {**effect.null_values(ranges), **shapes}
            try:
                if strength:
                    columns = [self.column(effect, base, name) for name in strength]
                    lower = np.array([effect.parameter(n).lower - base[n] for n in strength])
                    upper = np.array([effect.parameter(n).upper - base[n] for n in strength])
                else:
                    columns = [self._difference(self._residual_with(effect, base))]
                    lower, upper = np.zeros(1), np.ones(1)
            except FloatingPointError as error:
                candidate = Candidate(effect, strength, shapes, {}, 0.0, 0.0, 1, 1.0,
                                      note=str(error))
                best = best or candidate
                continue
            projected = self.projector.project(_by_window(columns))
            phi, explained, statistic = self._test(projected, lower, upper)
            dof = max(len(strength), 1)
            candidate = Candidate(
                effect, strength, shapes,
                {n: float(base[n] + v) for n, v in zip(strength, phi, strict=False)},
                explained, statistic, dof, float(chi2.sf(statistic, dof)),
                note="" if strength else f"switched on: {phi[0]:.2f} of the way")
            if best is None or candidate.explained > best.explained:
                best = candidate
        assert best is not None
        best.tests = len(combos)
        best.p_value = min(1.0, best.p_value * len(combos))  # the best of several shapes
        return best

    def generic(self, effect: Effect, alpha: float, max_features: int) -> Candidate:
        """Forward selection of dictionary features, each kept only if it adds
        significantly (Bonferroni over the features)."""
        base = effect.null_values(self.study.ranges)
        names = list(effect.null)
        columns = {}
        for name in names:
            try:
                columns[name] = self.project_single(self.column(effect, base, name))
            except FloatingPointError:
                continue
        lower = {n: effect.parameter(n).lower - base[n] for n in names}
        upper = {n: effect.parameter(n).upper - base[n] for n in names}

        def limits(chosen: list[str]) -> tuple[np.ndarray, np.ndarray]:
            return (np.array([lower[n] for n in chosen]), np.array([upper[n] for n in chosen]))

        selected: list[str] = []
        statistic_total, p_last = 0.0, 1.0
        residual = self.residual
        threshold = alpha / max(len(columns), 1)  # each step picks the best of many
        for _ in range(max_features):
            best_name, best_gain = None, 0.0
            for name in columns:
                if name in selected:
                    continue
                chosen = [columns[n] for n in (*selected, name)]
                _, gain, _ = self._test(_by_window(chosen), *limits([*selected, name]))
                if gain > best_gain:
                    best_name, best_gain = name, gain
            if best_name is None:
                break
            # The marginal score of the new feature, given those already chosen.
            marginal = self._orthogonal(columns[best_name], [columns[n] for n in selected])
            unbounded = np.full(1, math.inf)
            _, _, best_stat = self._test(_by_window([marginal]), -unbounded, unbounded,
                                         residual)
            p_value = float(chi2.sf(best_stat, 1))
            if p_value >= threshold:
                break
            selected.append(best_name)
            statistic_total += best_stat
            p_last = p_value
            chosen = [columns[n] for n in selected]
            phi, _, _ = self._test(_by_window(chosen), *limits(selected))
            fitted = self._flatten(_by_window(chosen)) @ phi
            residual = [r + f for r, f in zip(self.residual, self._unflatten(fitted),
                                               strict=True)]
        if not selected:
            return Candidate(effect, (), {}, {}, 0.0, 0.0, 1, 1.0, tests=len(columns),
                             note="no feature adds significantly")
        chosen = [columns[n] for n in selected]
        phi, explained, _ = self._test(_by_window(chosen), *limits(selected))
        return Candidate(effect, tuple(selected), {}, dict(zip(selected, map(float, phi),
                                                               strict=True)),
                         explained, statistic_total, len(selected), p_last,
                         tests=len(columns), significant=True)

    def project_single(self, column: list[np.ndarray]) -> list[np.ndarray]:
        return [c[:, 0] for c in self.projector.project([c[:, None] for c in column])]

    def _orthogonal(self, column: list[np.ndarray],
                    others: list[list[np.ndarray]]) -> list[np.ndarray]:
        if not others:
            return column
        c = np.concatenate(column)
        basis = self._flatten(_by_window(others))
        coefficients = np.linalg.lstsq(basis, c, rcond=None)[0]
        return self._unflatten(c - basis @ coefficients)


def _by_window(columns: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Per-parameter lists of per-window columns → per-window matrices."""
    return [np.column_stack(parts) for parts in zip(*columns, strict=True)]


def screen(study: Study, fit: FitResult, effects: tuple[Effect, ...],
           alpha: float) -> tuple[list[Candidate], int]:
    """Every physical candidate at its best shape, most explanatory first, and the number of
    simulation passes it took."""
    screen_ = Screen(study, fit)
    candidates = [screen_.physical(effect) for effect in effects]
    for candidate in candidates:
        candidate.significant = candidate.p_value < alpha and candidate.explained > 0
    candidates.sort(key=lambda c: -c.explained)
    return candidates, screen_.passes
