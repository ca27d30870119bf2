"""The event-exact hybrid integrator (numba).

Method. An explicit Dormand–Prince 5(4) pair (scipy's RK45 tableau and its 4th-order dense
output) with error control integrates one *segment* at a time: an interval over which the
relay command is constant. The caller splits time at the exact switching edges, so edges are
never sampled. Inside a segment the right-hand side is smooth within a *mode*:

- Coulomb friction on each axis is either slipping (sign s = ±1, friction σ·s) or sticking
  (velocity held at exactly 0 and the friction force is whatever keeps it there);
- the stop contact is active when y > y_imp and k_imp(y − y_imp) + c_imp ẏ > 0 (it only pushes).

Each mode has guard functions that are positive while the mode holds (s·v for slip,
σ − |F_required| for stick, ±min(y − y_imp, contact force) for the stop). After every accepted
step the guards are checked at interior points and at the step end; a sign change is located
on the dense output by bisection to `EVENT_TIME_TOL`, the step is cut there, the mode is
switched and integration restarts. At a velocity zero crossing the stick test uses the force
the constraint needs (with the other axis in its current mode): stick if it is within ±σ,
otherwise slip in the direction of that force. While the relay is open the current is 0.

With `eps_theta, eps_y > 0` the Coulomb law is regularised as σ·tanh(v/eps) instead (no stick
events); `tests/model/test_friction_regularisation.py` quantifies that error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from scipy.integrate._ivp.rk import RK45

from rig.model.terms import TERM_FUNCTION_TYPE

# Core parameter vector layout.
M1L1, M2L2, PHI, SUM_M, SUM_J, GRAVITY, SIGMA_THETA, SIGMA_Y = 0, 1, 2, 3, 4, 5, 6, 7
STOP_Y, STOP_K, STOP_C, EPS_THETA, EPS_Y = 8, 9, 10, 11, 12
# Clamps for the identification experiments: support clamped (y ≡ 0, pendulum free decay) or
# pendulum axis held (θ̇ ≡ 0, e.g. pendulums removed for the support's free vibration).
CLAMP_Y, CLAMP_THETA = 13, 14
CORE_SIZE = 15

# Mode vector layout: friction mode per axis (-1, +1 slipping; 0 sticking), contact 0/1.
MODE_THETA, MODE_Y, MODE_CONTACT = 0, 1, 2

# Stats vector layout.
STAT_STEPS, STAT_REJECTED, STAT_EVENTS, STAT_IMPACTS, STAT_RHS = 0, 1, 2, 3, 4

EVENT_TIME_TOL = 1e-12
_A = np.ascontiguousarray(RK45.A, dtype=np.float64)
_B = np.ascontiguousarray(RK45.B, dtype=np.float64)
_C = np.ascontiguousarray(RK45.C, dtype=np.float64)
_E = np.ascontiguousarray(RK45.E, dtype=np.float64)
_P = np.ascontiguousarray(RK45.P, dtype=np.float64)
# Characteristic magnitudes of (y, ẏ, θ, θ̇, i): absolute tolerance is atol times these.
STATE_SCALE = np.array([1e-2, 1e-1, 1.0, 10.0, 10.0])


@njit(cache=True)
def _accelerations(terms, core, p, t, x, modes, relay, out, required):
    """Fill out[0:5] with dx/dt; required[0:2] = friction (θ, y) that the constraint needs.
    `required[2:6]` is scratch space for the terms' forces."""
    forces = required[2:6]
    forces[:] = 0.0
    terms(t, x, relay, p, forces)
    theta, theta_dot, y, y_dot = x[2], x[3], x[0], x[1]
    # Ds = m1l1 sin(θ+φ) + m2l2 sin(θ−φ) = a sinθ + b cosθ, Dc = a cosθ − b sinθ.
    a = (core[M1L1] + core[M2L2]) * math.cos(core[PHI])
    b = (core[M1L1] - core[M2L2]) * math.sin(core[PHI])
    sin_theta, cos_theta = math.sin(theta), math.cos(theta)
    ds = a * sin_theta + b * cos_theta
    dc = a * cos_theta - b * sin_theta
    py = forces[0] - dc * theta_dot * theta_dot
    if modes[MODE_CONTACT] == 1:
        py -= core[STOP_K] * (y - core[STOP_Y]) + core[STOP_C] * y_dot
    pt = forces[1] - core[GRAVITY] * ds
    sum_m, sum_j = core[SUM_M], core[SUM_J]
    required[0] = 0.0
    required[1] = 0.0
    if core[CLAMP_Y] > 0.0 or core[CLAMP_THETA] > 0.0:
        y_acc, theta_acc = _clamped(core, modes, py, pt, theta_dot, y_dot, required)
    elif core[EPS_THETA] > 0.0 and core[EPS_Y] > 0.0:
        pt -= core[SIGMA_THETA] * math.tanh(theta_dot / core[EPS_THETA])
        py -= core[SIGMA_Y] * math.tanh(y_dot / core[EPS_Y])
        det = sum_m * sum_j - ds * ds
        y_acc = (sum_j * py - ds * pt) / det
        theta_acc = (sum_m * pt - ds * py) / det
    else:
        mt, my = modes[MODE_THETA], modes[MODE_Y]
        if mt != 0:
            pt -= core[SIGMA_THETA] * mt
        if my != 0:
            py -= core[SIGMA_Y] * my
        if mt != 0 and my != 0:
            det = sum_m * sum_j - ds * ds
            y_acc = (sum_j * py - ds * pt) / det
            theta_acc = (sum_m * pt - ds * py) / det
        elif mt == 0 and my != 0:
            theta_acc = 0.0
            y_acc = py / sum_m
            required[0] = pt - ds * y_acc
        elif mt != 0 and my == 0:
            y_acc = 0.0
            theta_acc = pt / sum_j
            required[1] = py - ds * theta_acc
        else:
            y_acc = 0.0
            theta_acc = 0.0
            required[0] = pt
            required[1] = py
    out[0] = y_dot
    out[1] = y_acc
    out[2] = theta_dot
    out[3] = theta_acc
    if relay > 0.5:
        out[4] = forces[2] / forces[3]
    else:
        out[4] = 0.0


@njit(cache=True)
def _one_axis(inertia, applied, velocity, sigma, eps, mode):
    """Acceleration of a single free axis and the friction it needs when stuck."""
    if eps > 0.0:
        return (applied - sigma * math.tanh(velocity / eps)) / inertia, 0.0
    if mode != 0:
        return (applied - sigma * mode) / inertia, 0.0
    return 0.0, applied


@njit(cache=True)
def _clamped(core, modes, py, pt, theta_dot, y_dot, required):
    """(ÿ, θ̈) with one axis clamped: only the other moves, its friction as usual."""
    y_acc = 0.0
    theta_acc = 0.0
    if core[CLAMP_Y] > 0.0 and core[CLAMP_THETA] <= 0.0:
        theta_acc, required[0] = _one_axis(
            core[SUM_J], pt, theta_dot, core[SIGMA_THETA], core[EPS_THETA], modes[MODE_THETA]
        )
    elif core[CLAMP_THETA] > 0.0 and core[CLAMP_Y] <= 0.0:
        y_acc, required[1] = _one_axis(
            core[SUM_M], py, y_dot, core[SIGMA_Y], core[EPS_Y], modes[MODE_Y]
        )
    return y_acc, theta_acc


@njit(cache=True)
def _guards(terms, core, p, t, x, modes, relay, g, scratch, required):
    """Guard functions of the current mode: each is positive while the mode holds."""
    mt, my = modes[MODE_THETA], modes[MODE_Y]
    if core[EPS_THETA] > 0.0 and core[EPS_Y] > 0.0:
        g[0] = 1.0
        g[1] = 1.0
    else:
        if mt == 0 or my == 0:
            _accelerations(terms, core, p, t, x, modes, relay, scratch, required)
        g[0] = mt * x[3] if mt != 0 else core[SIGMA_THETA] - abs(required[0])
        g[1] = my * x[1] if my != 0 else core[SIGMA_Y] - abs(required[1])
    if core[CLAMP_THETA] > 0.0:
        g[0] = 1.0
    if core[CLAMP_Y] > 0.0:
        g[1] = 1.0
    # Scale y-guards so that a fixed time tolerance means the same everywhere.
    penetration = x[0] - core[STOP_Y]
    contact_force = core[STOP_K] * penetration + core[STOP_C] * x[1]
    m = min(penetration * core[STOP_K], contact_force)
    g[2] = m if modes[MODE_CONTACT] == 1 else -m
    if core[STOP_K] <= 0.0:
        g[2] = 1.0


@njit(cache=True)
def _dense(x_old, h, q, theta, out):
    for j in range(x_old.shape[0]):
        acc = 0.0
        power = theta
        for k in range(4):
            acc += q[j, k] * power
            power *= theta
        out[j] = x_old[j] + h * acc


@njit(cache=True)
def _switch_axis(
    terms, core, p, t, x, modes, relay, scratch, required, axis, velocity_index, sigma
):
    # A slipping axis whose velocity reached zero sticks if the force the constraint needs is
    # within ±σ, else slips in that force's direction; a stuck axis whose needed force reached
    # σ slips in its direction (no second test: at the root |force| = σ up to rounding).
    was_slipping = modes[axis] != 0
    x[velocity_index] = 0.0
    modes[axis] = 0
    _accelerations(terms, core, p, t, x, modes, relay, scratch, required)
    force = required[axis]
    if abs(force) > sigma or not was_slipping:
        modes[axis] = 1 if force > 0.0 else -1


@njit(cache=True)
def _switch_mode(terms, core, p, t, x, modes, relay, g, scratch, required):
    """Apply the mode change(s) whose guard is not positive; return impacts started."""
    impacts = 0
    if g[0] <= 0.0:
        _switch_axis(terms, core, p, t, x, modes, relay, scratch, required, 0, 3, core[SIGMA_THETA])
    if g[1] <= 0.0:
        _switch_axis(terms, core, p, t, x, modes, relay, scratch, required, 1, 1, core[SIGMA_Y])
    if g[2] <= 0.0:
        if modes[MODE_CONTACT] == 0:
            modes[MODE_CONTACT] = 1
            impacts += 1
        else:
            modes[MODE_CONTACT] = 0
    return impacts


@njit(
    types.void(
        TERM_FUNCTION_TYPE,
        types.float64[::1],
        types.float64[::1],
        types.float64,
        types.float64[::1],
        types.float64,
        types.int64[::1],
    ),
    cache=True,
    nogil=True,  # callers may run simulations on several threads
)
def initial_modes(terms, core, p, t, x, relay, modes):
    """Choose the consistent mode for a state (used at start and after kicks)."""
    scratch = np.zeros(5)
    required = np.zeros(6)
    modes[MODE_CONTACT] = 0
    penetration = x[0] - core[STOP_Y]
    if (
        core[STOP_K] > 0.0
        and penetration > 0.0
        and (core[STOP_K] * penetration + core[STOP_C] * x[1] > 0.0)
    ):
        modes[MODE_CONTACT] = 1
    modes[MODE_THETA] = 1 if x[3] > 0.0 else (-1 if x[3] < 0.0 else 0)
    modes[MODE_Y] = 1 if x[1] > 0.0 else (-1 if x[1] < 0.0 else 0)
    for _ in range(2):  # stuck axes: slip where the needed force exceeds σ
        _accelerations(terms, core, p, t, x, modes, relay, scratch, required)
        if modes[MODE_THETA] == 0 and abs(required[0]) > core[SIGMA_THETA]:
            modes[MODE_THETA] = 1 if required[0] > 0.0 else -1
        if modes[MODE_Y] == 0 and abs(required[1]) > core[SIGMA_Y]:
            modes[MODE_Y] = 1 if required[1] > 0.0 else -1


# Argument types shared by the two integration entry points: (terms, core, p, x, modes),
# (sample_times, samples) and (h, rtol, atol, max_step, stats, impact_times).
_MODEL_ARGS = (
    TERM_FUNCTION_TYPE,
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
    types.int64[::1],
)
_SAMPLE_ARGS = (types.float64[::1], types.float64[:, ::1])
_STEP_ARGS = (
    types.float64,
    types.float64,
    types.float64,
    types.float64,
    types.int64[::1],
    types.float64[::1],
)


@njit(
    types.float64(
        *_MODEL_ARGS,
        types.float64,  # t0
        types.float64,  # t1
        types.float64,  # relay
        *_SAMPLE_ARGS,
        types.int64,  # first_sample
        *_STEP_ARGS,
    ),
    cache=True,
    nogil=True,  # callers may run simulations on several threads
)
def integrate_segment(
    terms,
    core,
    p,
    x,
    modes,
    t0,
    t1,
    relay,
    sample_times,
    samples,
    first_sample,
    h,
    rtol,
    atol,
    max_step,
    stats,
    impact_times,
):
    """Integrate x from t0 to t1 with the relay fixed; fill `samples[k]` for every
    `sample_times[k]` in [t0, t1] from index `first_sample`; return the next step size.

    `x` and `modes` are updated in place; `stats` accumulates counters; impact start times are
    written to `impact_times` (as many as fit; `stats[STAT_IMPACTS]` counts them all)."""
    n = x.shape[0]
    k_stages = np.zeros((7, n))
    x_new = np.empty(n)
    x_tmp = np.empty(n)
    q = np.empty((n, 4))
    g_old = np.empty(3)
    g_new = np.empty(3)
    scratch = np.zeros(5)
    required = np.zeros(6)
    scale = np.empty(n)
    next_sample = first_sample
    n_samples = sample_times.shape[0]
    t = t0
    if relay < 0.5:
        x[4] = 0.0
    _accelerations(terms, core, p, t, x, modes, relay, k_stages[0], required)
    stats[STAT_RHS] += 1
    _guards(terms, core, p, t, x, modes, relay, g_old, scratch, required)
    while next_sample < n_samples and sample_times[next_sample] <= t:
        samples[next_sample, :] = x
        next_sample += 1
    while t < t1:
        h = min(h, max_step)
        last = False
        if t + h >= t1 or t1 - (t + h) < 1e-9 * h:
            h = t1 - t
            last = True
        for s in range(1, 6):
            for j in range(n):
                acc = 0.0
                for r in range(s):
                    acc += _A[s, r] * k_stages[r, j]
                x_tmp[j] = x[j] + h * acc
            _accelerations(
                terms, core, p, t + _C[s] * h, x_tmp, modes, relay, k_stages[s], required
            )
        for j in range(n):
            acc = 0.0
            for r in range(6):
                acc += _B[r] * k_stages[r, j]
            x_new[j] = x[j] + h * acc
        _accelerations(terms, core, p, t + h, x_new, modes, relay, k_stages[6], required)
        stats[STAT_RHS] += 6
        error = 0.0
        for j in range(n):
            acc = 0.0
            for r in range(7):
                acc += _E[r] * k_stages[r, j]
            magnitude = max(abs(x[j]), abs(x_new[j]))
            if j == 2:
                magnitude = 2.0 * math.pi  # angle: absolute accuracy, however far it has turned
            scale[j] = atol * STATE_SCALE[j] + rtol * magnitude
            e = h * acc / scale[j]
            error += e * e
        error = math.sqrt(error / n)
        if error > 1.0:
            stats[STAT_REJECTED] += 1
            h *= max(0.2, 0.9 * error**-0.2)
            continue
        stats[STAT_STEPS] += 1
        for j in range(n):
            for c in range(4):
                acc = 0.0
                for r in range(7):
                    acc += k_stages[r, j] * _P[r, c]
                q[j, c] = acc
        # Look for a guard sign change at interior points and at the end of the step.
        event_lo, event_hi = -1.0, -1.0
        previous_fraction = 0.0
        for fraction in (0.5, 1.0):
            if fraction < 1.0:
                _dense(x, h, q, fraction, x_tmp)
            else:
                x_tmp[:] = x_new
            _guards(terms, core, p, t + fraction * h, x_tmp, modes, relay, g_new, scratch, required)
            if g_new[0] <= 0.0 or g_new[1] <= 0.0 or g_new[2] <= 0.0:
                event_lo, event_hi = previous_fraction, fraction
                break
            previous_fraction = fraction
        if event_hi < 0.0:
            t_end = t1 if last else t + h
            while next_sample < n_samples and sample_times[next_sample] <= t_end:
                _dense(x, h, q, (sample_times[next_sample] - t) / h, samples[next_sample])
                next_sample += 1
            x[:] = x_new
            t = t_end
            for j in range(n):
                k_stages[0, j] = k_stages[6, j]
            if error < 1e-10:
                h *= 10.0
            else:
                h *= min(10.0, 0.9 * error**-0.2)
            continue
        # Bisection for the earliest time some guard becomes non-positive.
        lo, hi = event_lo, event_hi
        while (hi - lo) * h > EVENT_TIME_TOL:
            mid = 0.5 * (lo + hi)
            _dense(x, h, q, mid, x_tmp)
            _guards(terms, core, p, t + mid * h, x_tmp, modes, relay, g_new, scratch, required)
            if g_new[0] <= 0.0 or g_new[1] <= 0.0 or g_new[2] <= 0.0:
                hi = mid
            else:
                lo = mid
        t_event = t + hi * h
        while next_sample < n_samples and sample_times[next_sample] <= t_event:
            _dense(x, h, q, (sample_times[next_sample] - t) / h, samples[next_sample])
            next_sample += 1
        _dense(x, h, q, hi, x_tmp)
        x[:] = x_tmp
        _guards(terms, core, p, t_event, x, modes, relay, g_new, scratch, required)
        started = _switch_mode(terms, core, p, t_event, x, modes, relay, g_new, scratch, required)
        for _ in range(started):
            count = stats[STAT_IMPACTS]
            if count < impact_times.shape[0]:
                impact_times[count] = t_event
            stats[STAT_IMPACTS] += 1
        stats[STAT_EVENTS] += 1
        t = t_event
        _accelerations(terms, core, p, t, x, modes, relay, k_stages[0], required)
        stats[STAT_RHS] += 1
        h = max(h * (hi - 0.0), 1e-6) if hi > 0.0 else 1e-6
    while next_sample < n_samples and sample_times[next_sample] <= t1:
        samples[next_sample, :] = x
        next_sample += 1
    return h


@njit(
    types.float64(
        *_MODEL_ARGS,
        types.float64[::1],  # edge_times
        types.int64[::1],  # edge_levels
        types.float64,  # t_end
        *_SAMPLE_ARGS,
        *_STEP_ARGS,
    ),
    cache=True,
    nogil=True,  # callers may run simulations on several threads
)
def integrate_edges(
    terms,
    core,
    p,
    x,
    modes,
    edge_times,
    edge_levels,
    t_end,
    sample_times,
    samples,
    h,
    rtol,
    atol,
    max_step,
    stats,
    impact_times,
):
    """Integrate from edge_times[0] to t_end through every relay edge (level after each edge in
    edge_levels): `integrate_segment` per segment, without a trip back to Python. A sample at
    an edge time holds the state just before the edge. Impact times go to `impact_times` at
    the running count `stats[STAT_IMPACTS]` (as many as fit)."""
    n_edges = edge_times.shape[0]
    n_samples = sample_times.shape[0]
    first = 0
    for index in range(n_edges):
        start = edge_times[index]
        end = edge_times[index + 1] if index + 1 < n_edges else t_end
        if end > t_end:
            end = t_end
        if start >= t_end:
            break
        relay = float(edge_levels[index])
        if index > 0:
            while first < n_samples and sample_times[first] <= start:
                first += 1
            if relay < 0.5:
                x[4] = 0.0
            initial_modes(terms, core, p, start, x, relay, modes)
            h = min(h, 1e-4)  # the force jumps at an edge: restart with a small step
        h = integrate_segment(
            terms,
            core,
            p,
            x,
            modes,
            start,
            end,
            relay,
            sample_times,
            samples,
            first,
            h,
            rtol,
            atol,
            max_step,
            stats,
            impact_times,
        )
    return h
