"""Least squares with many small nuisance blocks: Levenberg–Marquardt whose normal equations are
solved by eliminating each window's initial state (a Schur complement), and the covariance of
the global parameters with the nuisance profiled out.

The residual of window w depends on the global parameters (columns A_w) and on its own initial
state only (columns B_w), so JᵀJ is an arrow matrix: a p×p global block, one s×s block per
window and the couplings A_wᵀB_w. Eliminating the s×s blocks costs O(windows·s³) and leaves a
p×p system; nothing of size (p + s·windows)² is ever formed.

Covariance (`covariance`): with Ã_w = (I − B_w(B_wᵀB_w)⁻¹B_wᵀ)A_w the profiled Jacobian,
H = Σ Ã_wᵀÃ_w and the scores s_t = Ã_t r_t, the sandwich H⁻¹ M H⁻¹ with a Newey–West (Bartlett)
long-run estimate M of the scores' covariance, taken within each window and signal with a lag
window L. It reduces to σ²H⁻¹ for white residuals and stays honest when they are correlated
(quantisation at slow motion, model error): the plain σ²H⁻¹ is returned beside it."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import fftconvolve

# Relative ridge keeping the per-window blocks invertible when a state does not matter
# (a pendulum at rest has no information on its velocity until it moves).
_RIDGE = 1e-10


@dataclass
class Blocks:
    """Weighted residuals and Jacobian columns, window by window."""

    r: list[np.ndarray]  # (n_w,)
    A: list[np.ndarray]  # (n_w, p) d r / d global parameters
    B: list[np.ndarray]  # (n_w, s) d r / d the window's own nuisance
    segments: list[list[tuple[int, int]]]  # per window, row ranges of each signal

    @property
    def cost(self) -> float:
        return 0.5 * float(sum(np.dot(r, r) for r in self.r))


def _inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive semi-definite matrix whose variables have wildly
    different scales (metres next to newtons per cubic metre): equilibrated by its diagonal
    first, so the small ridge and the pseudo-inverse's cut-off are relative to each
    variable's own scale. A variable with no information at all (a zero row: the angle of a
    pendulum held by friction, its samples left out) gets zeros, as in the pseudo-inverse."""
    out = np.zeros_like(matrix)
    live = np.diag(matrix) > 0
    if not live.any():
        return out
    block = matrix[np.ix_(live, live)]
    d = np.sqrt(np.diag(block))
    scaled = block / np.outer(d, d)
    inverse = np.linalg.pinv(scaled + _RIDGE * np.eye(len(block)), rcond=1e-12,
                             hermitian=True)
    out[np.ix_(live, live)] = inverse / np.outer(d, d)
    return out


def damped_step(blocks: Blocks, lam: float) -> tuple[np.ndarray, list[np.ndarray],
                                                     float]:
    """The Levenberg–Marquardt step (global, per-window) minimising the linearised cost with
    Marquardt damping λ·diag(JᵀJ); returns also the predicted cost reduction."""
    p = blocks.A[0].shape[1] if blocks.A else 0
    schur = np.zeros((p, p))
    rhs = np.zeros(p)
    parts = []
    for r, a, b in zip(blocks.r, blocks.A, blocks.B, strict=True):
        ata, atr = a.T @ a, a.T @ r
        schur += ata
        rhs -= atr
        btb = b.T @ b
        u = btb + lam * np.diag(np.diag(btb)) if b.shape[1] else btb
        u_inv = _inverse(u) if b.shape[1] else np.zeros((0, 0))
        w = a.T @ b
        btr = b.T @ r
        parts.append((u_inv, w, btr))
    schur_damped = schur + lam * np.diag(np.diag(schur))
    for u_inv, w, btr in parts:
        schur_damped -= w @ u_inv @ w.T
        rhs += w @ u_inv @ btr
    d = np.sqrt(np.maximum(np.diag(schur), 1e-300))
    delta_global = (np.linalg.lstsq(schur_damped / np.outer(d, d), rhs / d, rcond=1e-13)[0] / d
                    if p else np.zeros(0))
    delta_states = [-(u_inv @ (btr + w.T @ delta_global)) for u_inv, w, btr in parts]
    predicted = 0.0
    for r, a, b, db in zip(blocks.r, blocks.A, blocks.B, delta_states, strict=True):
        change = a @ delta_global + b @ db
        predicted -= float(np.dot(r, change) + 0.5 * np.dot(change, change))
    return delta_global, delta_states, predicted


@dataclass
class Bounds:
    lower: np.ndarray
    upper: np.ndarray
    periodic: np.ndarray  # bool: wrap into [lower, upper) instead of clipping

    def __post_init__(self) -> None:
        self.periodic = np.asarray(self.periodic, dtype=bool).reshape(self.lower.shape)

    def apply(self, x: np.ndarray) -> np.ndarray:
        out = np.clip(x, self.lower, self.upper)
        p = self.periodic
        out[p] = self.lower[p] + np.mod(x[p] - self.lower[p], self.upper[p] - self.lower[p])
        return out


@dataclass
class SolverResult:
    x: np.ndarray
    states: np.ndarray  # (windows, s)
    blocks: Blocks  # residuals and Jacobian at (close to) the solution
    cost: float
    iterations: int
    converged: bool
    message: str


Evaluate = Callable[[np.ndarray, np.ndarray], list[np.ndarray] | None]
Linearise = Callable[[np.ndarray, np.ndarray, list[np.ndarray]], Blocks]


def levenberg_marquardt(
    evaluate: Evaluate,
    linearise: Linearise,
    x0: np.ndarray,
    states0: np.ndarray,
    bounds: Bounds,
    max_iterations: int = 40,
    gain_tol: float = 0.01,
    stall_gain: float = 1e-5,
    on_iteration: Callable[[int, float], None] | None = None,
) -> SolverResult:
    """Minimise ½Σ‖r_w(x, states_w)‖² over x (bounded) and the per-window states.
    `evaluate` returns the residuals or None when the model cannot be simulated there."""
    x, states = bounds.apply(np.asarray(x0, float)), np.array(states0, float)
    residuals = evaluate(x, states)
    if residuals is None:
        raise ValueError("the model cannot be simulated at the starting values")
    blocks = linearise(x, states, residuals)
    residual_count = sum(len(r) for r in residuals)
    fitted = max(x.size + states.size, 1)
    lam, nu = 1e-3, 2.0
    converged, message, iteration = False, "maximum iterations reached", 0
    gains: list[float] = []
    for iteration in range(1, max_iterations + 1):
        cost = blocks.cost
        delta_x, delta_states, predicted = damped_step(blocks, lam)
        x_new = bounds.apply(x + delta_x)
        states_new = states + np.array(delta_states).reshape(states.shape)
        trial = evaluate(x_new, states_new)
        new_cost = math.inf if trial is None else 0.5 * float(sum(np.dot(r, r) for r in trial))
        rho = (cost - new_cost) / predicted if predicted > 0 else -1.0
        if on_iteration is not None:
            on_iteration(iteration, min(cost, new_cost))
        if np.isfinite(new_cost) and new_cost < cost:
            x, states = x_new, states_new
            gains.append(cost - new_cost)
            # Stagnation: the last accepted steps together gained less than `stall_gain` of
            # the cost (friction events make the cost kinked, so Gauss–Newton may crawl).
            if len(gains) >= 3 and sum(gains[-3:]) < stall_gain * new_cost:
                blocks = linearise(x, states, trial)  # type: ignore[arg-type]
                converged, message = True, "the cost stopped falling"
                break
            blocks = linearise(x, states, trial)  # type: ignore[arg-type]
            # Nielsen's update, but down to a tenth per step: a rejected step costs one
            # simulation pass, an accepted one a whole Jacobian, so reaching the
            # Gauss–Newton regime in fewer accepted steps is what saves time.
            lam *= max(0.1, 1.0 - (2.0 * min(rho, 1.0) - 1.0) ** 3)
            nu = 2.0
            # Converged when even the undamped (Gauss–Newton) step promises less than
            # `gain_tol` per fitted quantity, in units of the residual variance s²: a gain
            # g·s² means the quantities are about √(2g) standard errors from the minimum
            # (0.14 for 0.01), whatever the residuals' weights.
            variance = 2.0 * new_cost / max(residual_count - fitted, 1)
            if damped_step(blocks, 0.0)[2] <= gain_tol * variance * fitted:
                converged, message = True, "the Gauss–Newton step gains nothing more"
                break
        else:
            lam *= nu
            nu *= 2.0
            if lam > 1e12:
                converged, message = True, "no step reduces the cost (at a minimum)"
                break
    return SolverResult(x, states, blocks, blocks.cost, iteration, converged, message)


def profiled_columns(blocks: Blocks) -> list[np.ndarray]:
    """Ã_w: the global columns with each window's nuisance directions projected out."""
    out = []
    for a, b in zip(blocks.A, blocks.B, strict=True):
        if b.shape[1] == 0:
            out.append(a)
            continue
        out.append(a - b @ (_inverse(b.T @ b) @ (b.T @ a)))
    return out


def bartlett_long_run(scores: np.ndarray, lags: int) -> np.ndarray:
    """Σ_t Σ_|l|≤L (1 − |l|/(L+1)) s_t s_{t+l}ᵀ of one stationary stretch of scores: Sᵀ(K∗S)
    with K the Bartlett kernel, the convolution by FFT (a loop over hundreds of lags of
    quantised residuals cost more than the fit's simulations)."""
    reach = min(lags, len(scores) - 1)
    if reach < 1 or scores.size == 0:
        return scores.T @ scores
    kernel = 1.0 - np.abs(np.arange(-reach, reach + 1)) / (lags + 1.0)
    return scores.T @ fftconvolve(scores, kernel[:, None], mode="same", axes=0)


@dataclass
class Covariance:
    matrix: np.ndarray  # sandwich (HAC) covariance of the global parameters
    naive: np.ndarray  # σ² H⁻¹ with σ² the residual variance (white-noise assumption)
    information: np.ndarray  # H (profiled), for conditioning and correlations


def covariance(blocks: Blocks, lags: Sequence[int], dof: int) -> Covariance:
    """Covariance of the global parameters at the solution. `lags[k]` is the Bartlett lag
    window of signal k (the segments' order); `dof` = residuals − fitted quantities."""
    tilde = profiled_columns(blocks)
    p = tilde[0].shape[1] if tilde else 0
    h = np.zeros((p, p))
    meat = np.zeros((p, p))
    for t, r, segments in zip(tilde, blocks.r, blocks.segments, strict=True):
        h += t.T @ t
        for k, (lo, hi) in enumerate(segments):
            if hi > lo:
                meat += bartlett_long_run(t[lo:hi] * r[lo:hi, None], lags[k])
    h_inv = _inverse(h) if p else h
    sigma2 = 2.0 * blocks.cost / max(dof, 1)
    windows = len(blocks.r)
    small_sample = windows / max(windows - 1, 1)
    return Covariance(h_inv @ meat @ h_inv * small_sample, sigma2 * h_inv, h)
