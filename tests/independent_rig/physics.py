"""The rig's equations, written again from the physics (support on springs, pendulum pair,
Gaussian solenoid on an RL circuit switched by a relay) and integrated by a plain fixed-step
RK4, sharing nothing with `rig.model`. Optional extra effects (quadratic drag, Stribeck
friction, a cubic spring, iron saturation, eddy braking, the relay's on-state drop) let tests
check that identification finds what it was not told about.

Equations (SI; y up from the static equilibrium, θ the pair's angle, bobs at θ ± φ):

    [ΣM  Ds ] [ÿ]   [Fm − k y − k3 y³ − Fy(ẏ) − Fi − Dc θ̇²]
    [Ds  ΣJ ] [θ̈] = [−g Ds − Fθ(θ̇)                       ]

    Ds = m1 l1 sin(θ+φ) + m2 l2 sin(θ−φ),  Dc = m1 l1 cos(θ+φ) + m2 l2 cos(θ−φ)

Solenoid: gap s = s0 − y, G(s) = A/(B√(π/2)) exp(−2 s²/B²), L = L0 + G, dL/dy = 4 s G/B².
With saturation κ the flux is λ = L0 i + G i/√(1+κi²) (κ = 0: the plain law); the force
from the co-energy is Fm = G'(y) i²/(√(1+κi²)+1) (½ i² dL/dy at κ = 0) and the circuit

    (L0 + G (1+κi²)^(-3/2)) di/dt = V − R i − G'(y) ẏ i/√(1+κi²) − Vd tanh(i/0.2)

while the relay conducts; open, i = 0. V = Vs sin(2π f t + ϕ)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np

G = 9.80665
OPEN, CLOSED = 0, 1
IDEAL, ZERO_CROSS = 0, 1  # relay kinds: follows the command; on at V = 0, off at i = 0

# Indices of the packed parameter vector the kernel reads.
(
    _SUM_M, _M1L1, _M2L2, _PHI, _SUM_J, _K, _K3, _CY, _SY, _DY, _SDY, _SVY,
    _CT, _ST, _DT, _SDT, _SVT, _KIMP, _CIMP, _YIMP, _L0, _A, _B, _S0, _R, _KAPPA,
    _EDDY, _VDROP, _VS, _OMEGA, _PHASE, _RELAY, _CLAMP_Y, _SIZE,
) = range(34)


@dataclass
class Physics:
    """The rig's physical constants (SI). The extras default to 0 (absent)."""

    support_mass: float = 1.612  # Mp
    conductor_mass: float = 0.376  # Mb
    m1: float = 0.0178
    m2: float = 0.01926
    l1: float = 0.034
    l2: float = 0.038
    j1: float = 1.6314e-5
    j2: float = 1.8073e-5
    half_angle: float = math.radians(22.5)  # φ
    stiffness: float = 278.0  # k [N/m]
    damping_y: float = 0.28  # cy [N s/m]
    coulomb_y: float = 0.195  # σy [N]
    damping_theta: float = 0.9e-5  # cθ [N m s/rad]
    coulomb_theta: float = 1.8e-3  # σθ [N m]
    impact_height: float = 0.02  # y_imp [m]
    impact_stiffness: float = 2e5  # [N/m]
    impact_damping: float = 50.0  # [N s/m]
    inductance_base: float = 1.9e-3  # L0 [H]
    inductance_area: float = 2.8e-5  # A [H m]
    inductance_width: float = 0.01  # B [m]
    gap_at_rest: float = 0.01  # s0 [m]
    resistance: float = 2.0  # R [Ω]
    supply_volts: float = 14.0  # Vs (amplitude) [V]
    mains_hz: float = 50.0
    mains_phase: float = 0.0  # ϕ [rad] at simulation time 0
    relay: int = IDEAL
    # Extras (0 = absent).
    cubic_stiffness: float = 0.0  # k3 [N/m³]
    drag_y: float = 0.0  # [N s²/m²]
    stribeck_drop_y: float = 0.0  # [N]
    stribeck_velocity_y: float = 0.01  # [m/s]
    drag_theta: float = 0.0  # [N m s²/rad²]
    stribeck_drop_theta: float = 0.0  # [N m]
    stribeck_velocity_theta: float = 1.0  # [rad/s]
    saturation: float = 0.0  # κ [1/A²]
    eddy: float = 0.0  # [N s/(m A²)]
    relay_drop_volts: float = 0.0  # on-state drop [V]

    @property
    def total_mass(self) -> float:
        return self.support_mass + self.conductor_mass + self.m1 + self.m2

    @property
    def total_inertia(self) -> float:
        return self.j1 + self.j2 + self.m1 * self.l1**2 + self.m2 * self.l2**2

    @property
    def hanging_angle(self) -> float:
        """θ at which Ds = 0 with both bobs below the shaft."""
        a, b, phi = self.m1 * self.l1, self.m2 * self.l2, self.half_angle
        return math.atan2((b - a) * math.sin(phi), (a + b) * math.cos(phi))

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def packed(self, clamp_support: bool = False) -> np.ndarray:
        p = np.zeros(_SIZE)
        p[_SUM_M], p[_SUM_J] = self.total_mass, self.total_inertia
        p[_M1L1], p[_M2L2], p[_PHI] = self.m1 * self.l1, self.m2 * self.l2, self.half_angle
        p[_K], p[_K3], p[_CY], p[_SY] = (self.stiffness, self.cubic_stiffness, self.damping_y,
                                         self.coulomb_y)
        p[_DY], p[_SDY], p[_SVY] = self.drag_y, self.stribeck_drop_y, self.stribeck_velocity_y
        p[_CT], p[_ST] = self.damping_theta, self.coulomb_theta
        p[_DT], p[_SDT], p[_SVT] = (self.drag_theta, self.stribeck_drop_theta,
                                    self.stribeck_velocity_theta)
        p[_KIMP], p[_CIMP], p[_YIMP] = (self.impact_stiffness, self.impact_damping,
                                        self.impact_height)
        p[_L0], p[_A], p[_B], p[_S0] = (self.inductance_base, self.inductance_area,
                                        self.inductance_width, self.gap_at_rest)
        p[_R], p[_KAPPA], p[_EDDY], p[_VDROP] = (self.resistance, self.saturation, self.eddy,
                                                 self.relay_drop_volts)
        p[_VS], p[_OMEGA], p[_PHASE] = (self.supply_volts, 2 * math.pi * self.mains_hz,
                                        self.mains_phase)
        p[_RELAY] = self.relay
        p[_CLAMP_Y] = 1.0 if clamp_support else 0.0
        return p


@numba.njit(cache=True)
def _sign(v: float) -> float:
    return 0.0 if v == 0.0 else math.copysign(1.0, v)


@numba.njit(cache=True)
def _derivative(t: float, x: np.ndarray, conducting: int, p: np.ndarray, out: np.ndarray) -> None:
    y, yd, th, thd, i = x[0], x[1], x[2], x[3], x[4]
    gap = p[_S0] - y
    bump = p[_A] / (p[_B] * math.sqrt(math.pi / 2.0)) * math.exp(-2.0 * (gap / p[_B]) ** 2)
    dl_dy = 4.0 * gap * bump / (p[_B] * p[_B])
    root = math.sqrt(1.0 + p[_KAPPA] * i * i)
    force = dl_dy * i * i / (root + 1.0) - p[_EDDY] * i * i * yd
    if conducting == CLOSED:
        volts = p[_VS] * math.sin(p[_OMEGA] * t + p[_PHASE])
        emf = dl_dy * yd * i / root
        out[4] = (volts - p[_R] * i - emf - p[_VDROP] * math.tanh(i / 0.2)) / (
            p[_L0] + bump / (root * root * root))
    else:
        out[4] = 0.0
    friction_y = (p[_CY] * yd + p[_SY] * _sign(yd) + p[_DY] * yd * abs(yd)
                  - p[_SDY] * (1.0 - math.exp(-((yd / p[_SVY]) ** 2))) * _sign(yd))
    friction_t = (p[_CT] * thd + p[_ST] * _sign(thd) + p[_DT] * thd * abs(thd)
                  - p[_SDT] * (1.0 - math.exp(-((thd / p[_SVT]) ** 2))) * _sign(thd))
    impact = 0.0
    if y > p[_YIMP]:
        impact = max(0.0, p[_KIMP] * (y - p[_YIMP]) + p[_CIMP] * yd)
    ds = p[_M1L1] * math.sin(th + p[_PHI]) + p[_M2L2] * math.sin(th - p[_PHI])
    dc = p[_M1L1] * math.cos(th + p[_PHI]) + p[_M2L2] * math.cos(th - p[_PHI])
    rhs_t = -G * ds - friction_t
    if p[_CLAMP_Y] > 0.0:
        out[0], out[1] = 0.0, 0.0
        out[2], out[3] = thd, rhs_t / p[_SUM_J]
        return
    rhs_y = force - p[_K] * y - p[_K3] * y * y * y - friction_y - impact - dc * thd * thd
    det = p[_SUM_M] * p[_SUM_J] - ds * ds
    out[0] = yd
    out[1] = (p[_SUM_J] * rhs_y - ds * rhs_t) / det
    out[2] = thd
    out[3] = (p[_SUM_M] * rhs_t - ds * rhs_y) / det


@numba.njit(cache=True)
def _rk4(t: float, x: np.ndarray, h: float, conducting: int, p: np.ndarray,
         k: np.ndarray, tmp: np.ndarray) -> None:
    _derivative(t, x, conducting, p, k[0])
    for j in range(5):
        tmp[j] = x[j] + 0.5 * h * k[0, j]
    _derivative(t + 0.5 * h, tmp, conducting, p, k[1])
    for j in range(5):
        tmp[j] = x[j] + 0.5 * h * k[1, j]
    _derivative(t + 0.5 * h, tmp, conducting, p, k[2])
    for j in range(5):
        tmp[j] = x[j] + h * k[2, j]
    _derivative(t + h, tmp, conducting, p, k[3])
    for j in range(5):
        x[j] += h * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j]) / 6.0


@numba.njit(cache=True)
def _run(p: np.ndarray, x0: np.ndarray, dt: float, steps: int, every: int,
         command_times: np.ndarray, command_levels: np.ndarray, kick_times: np.ndarray,
         kick_rates: np.ndarray, out: np.ndarray, conduction: np.ndarray) -> int:
    """Integrate `steps` steps of `dt` from t = 0; a command edge inside a step splits it (so
    an ideal relay switches exactly on time); a kick adds to θ̇ at its time. Rows of `out`
    every `every` steps: t, y, ẏ, θ, θ̇, i. `conduction` receives (time, level) rows of the
    relay's real edges; returns their count."""
    x = x0.copy()
    k = np.zeros((4, 5))
    tmp = np.zeros(5)
    command = 0
    conducting = OPEN
    next_command, next_kick, edges = 0, 0, 0
    t = 0.0
    row = 0
    for step in range(steps + 1):
        if step % every == 0:
            out[row, 0] = t
            out[row, 1:6] = x
            row += 1
        if step == steps:
            break
        end = (step + 1) * dt
        while True:
            t_cmd = command_times[next_command] if next_command < len(command_times) else 1e300
            t_kick = kick_times[next_kick] if next_kick < len(kick_times) else 1e300
            t_next = min(t_cmd, t_kick)
            if t_next > end:
                break
            if t_next > t:
                _rk4(t, x, t_next - t, conducting, p, k, tmp)
                t = t_next
            if t_kick <= t_cmd:
                x[3] += kick_rates[next_kick]
                next_kick += 1
                continue
            command = command_levels[next_command]
            next_command += 1
            if p[_RELAY] == IDEAL and command != conducting:
                conducting = command
                if conducting == OPEN:
                    x[4] = 0.0
                conduction[edges, 0], conduction[edges, 1] = t, conducting
                edges += 1
        before_v = math.sin(p[_OMEGA] * t + p[_PHASE])
        before_i = x[4]
        _rk4(t, x, end - t, conducting, p, k, tmp)
        t = end
        if p[_RELAY] == ZERO_CROSS:
            if conducting == OPEN and command == CLOSED:
                if before_v * math.sin(p[_OMEGA] * t + p[_PHASE]) <= 0.0:
                    conducting = CLOSED
                    conduction[edges, 0], conduction[edges, 1] = t, conducting
                    edges += 1
            elif conducting == CLOSED and command == OPEN and before_i * x[4] <= 0.0:
                conducting = OPEN
                x[4] = 0.0
                conduction[edges, 0], conduction[edges, 1] = t, conducting
                edges += 1
        if conducting == OPEN:
            x[4] = 0.0
    return edges


@dataclass
class Trajectory:
    """States on a regular grid (cubic Hermite between them) and the relay's real edges."""

    time: np.ndarray
    state: np.ndarray  # columns y, ẏ, θ, θ̇, i
    conduction_times: np.ndarray
    conduction_levels: np.ndarray

    def y(self, t: np.ndarray) -> np.ndarray:
        return _hermite(self.time, self.state[:, 0], self.state[:, 1], t)

    def theta(self, t: np.ndarray) -> np.ndarray:
        return _hermite(self.time, self.state[:, 2], self.state[:, 3], t)


def _hermite(grid: np.ndarray, value: np.ndarray, slope: np.ndarray, t: np.ndarray) -> np.ndarray:
    h = grid[1] - grid[0]
    k = np.clip(np.floor((t - grid[0]) / h).astype(np.int64), 0, len(grid) - 2)
    s = (t - grid[k]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * value[k] + (s3 - 2 * s2 + s) * h * slope[k]
            + (-2 * s3 + 3 * s2) * value[k + 1] + (s3 - s2) * h * slope[k + 1])


def integrate(physics: Physics, duration: float, initial: np.ndarray,
              command_times: np.ndarray | None = None,
              command_levels: np.ndarray | None = None,
              kicks: list[tuple[float, float]] | None = None, clamp_support: bool = False,
              dt: float = 2e-5, every: int = 5) -> Trajectory:
    """RK4 at `dt` over [0, duration] from `initial` (y, ẏ, θ, θ̇, i); the relay commanded
    by edges (times, 0/1 levels; all open when None); `kicks`: (time, Δθ̇) flicks."""
    steps = math.ceil(duration / dt)
    times = np.zeros(0) if command_times is None else np.asarray(command_times, float)
    levels = (np.zeros(0, np.int64) if command_levels is None
              else np.asarray(command_levels, np.int64))
    kick_t = np.array([k[0] for k in kicks or []], float)
    kick_r = np.array([k[1] for k in kicks or []], float)
    out = np.zeros((steps // every + 1, 6))
    conduction = np.zeros((2 * len(times) + 2, 2))
    edges = _run(physics.packed(clamp_support), np.asarray(initial, float), dt, steps, every,
                 times, levels, kick_t, kick_r, out, conduction)
    return Trajectory(out[:, 0], out[:, 1:], conduction[:edges, 0],
                      conduction[:edges, 1].astype(np.int64))
