"""An independent reference solution of the standard model (docs/model.md), written directly from
the equations in plain Python for scipy's `solve_ivp` (DOP853 or Radau at tight tolerance).

It shares no code with the numba kernel except the parameter values, so agreement between the
two is evidence that both are right. The hybrid parts use solve_ivp's terminal events: a
velocity zero crossing (stick test), the end of sticking, and stop contact begin/end. Slow by
design: it is the baseline the benchmark measures the kernel against."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from rig.model.rig_model import RigModel


class ReferenceModel:
    def __init__(self, model: RigModel) -> None:
        v = model.values
        extra = {t.name for t in model.terms} - {
            "spring",
            "viscous_y",
            "viscous_theta",
            "solenoid",
            "circuit",
            "supply",
        }
        if extra:
            raise ValueError(f"the reference solves the standard model only; extra: {extra}")
        self.m1l1 = v["pendulums.m1"] * v["pendulums.l1"]
        self.m2l2 = v["pendulums.m2"] * v["pendulums.l2"]
        self.phi = v["pendulums.subtended_angle"] / 2
        self.sum_m = (
            v["pendulums.m1"]
            + v["pendulums.m2"]
            + v["support.mass_support"]
            + v["support.mass_conductor"]
        )
        self.sum_j = (
            v["pendulums.j1"]
            + v["pendulums.j2"]
            + v["pendulums.m1"] * v["pendulums.l1"] ** 2
            + v["pendulums.m2"] * v["pendulums.l2"] ** 2
        )
        self.g = v["gravity.g"]
        self.k = v["spring.stiffness"]
        self.c_y, self.c_theta = v["viscous_y.c"], v["viscous_theta.c"]
        self.sigma_y, self.sigma_theta = v["coulomb.sigma_y"], v["coulomb.sigma_theta"]
        self.y_imp, self.k_imp, self.c_imp = (
            v["stop.position"],
            v["stop.stiffness"],
            v["stop.damping"],
        )
        self.l0, self.a, self.b, self.s0 = (
            v["solenoid.l0"],
            v["solenoid.a"],
            v["solenoid.b"],
            v["solenoid.gap_at_rest"],
        )
        self.r = v["circuit.resistance"]
        self.vs, self.f_mains, self.phase = (
            v["supply.voltage"],
            v["supply.frequency"],
            v["supply.phase"],
        )

    def inductance(self, y: float) -> tuple[float, float]:
        """L and dL/dy at support position y."""
        s = self.s0 - y
        gauss = self.a / (self.b * math.sqrt(math.pi / 2)) * math.exp(-2 * (s / self.b) ** 2)
        dl_ds = gauss * (-4 * s / self.b**2)
        return self.l0 + gauss, -dl_ds

    def solve(self, t: float, x: np.ndarray, mode: tuple[int, int, int], relay: int):
        """Accelerations and the friction each stuck axis needs: (dx, f_theta, f_y)."""
        y, yd, th, thd, i = x
        mt, my, contact = mode
        ds = self.m1l1 * math.sin(th + self.phi) + self.m2l2 * math.sin(th - self.phi)
        dc = self.m1l1 * math.cos(th + self.phi) + self.m2l2 * math.cos(th - self.phi)
        big_l, dl_dy = self.inductance(y)
        magnetic = 0.5 * i * i * dl_dy
        impact = self.k_imp * (y - self.y_imp) + self.c_imp * yd if contact else 0.0
        rhs_y = magnetic - self.c_y * yd - impact - self.k * y - dc * thd**2 - self.sigma_y * my
        rhs_t = -self.c_theta * thd - self.g * ds - self.sigma_theta * mt
        need_t = need_y = 0.0
        if mt and my:
            yacc, tacc = np.linalg.solve([[self.sum_m, ds], [ds, self.sum_j]], [rhs_y, rhs_t])
        elif my:  # θ stuck
            tacc, yacc = 0.0, rhs_y / self.sum_m
            need_t = rhs_t - ds * yacc
        elif mt:  # y stuck
            yacc, tacc = 0.0, rhs_t / self.sum_j
            need_y = rhs_y - ds * tacc
        else:
            yacc = tacc = 0.0
            need_t, need_y = rhs_t, rhs_y
        if relay:
            volts = self.vs * math.sin(2 * math.pi * self.f_mains * t + self.phase)
            di = (volts - self.r * i - dl_dy * yd * i) / big_l
        else:
            di = 0.0
        return np.array([yd, yacc, thd, tacc, di]), need_t, need_y

    def guards(self, mode: tuple[int, int, int], relay: int) -> list[Callable]:
        mt, my, contact = mode

        def theta_guard(t: float, x: np.ndarray) -> float:
            if mt:
                return mt * x[3]
            return self.sigma_theta - abs(self.solve(t, x, mode, relay)[1])

        def y_guard(t: float, x: np.ndarray) -> float:
            if my:
                return my * x[1]
            return self.sigma_y - abs(self.solve(t, x, mode, relay)[2])

        def contact_guard(t: float, x: np.ndarray) -> float:
            pen = x[0] - self.y_imp
            m = min(self.k_imp * pen, self.k_imp * pen + self.c_imp * x[1])
            return m if contact else -m

        for guard in (theta_guard, y_guard, contact_guard):
            guard.terminal = True
            guard.direction = -1
        return [theta_guard, y_guard, contact_guard]

    def next_mode(
        self, t: float, x: np.ndarray, mode: tuple[int, int, int], which: int, relay: int
    ) -> tuple[tuple[int, int, int], np.ndarray]:
        modes = list(mode)
        x = x.copy()
        if which == 2:
            modes[2] = 1 - modes[2]
            return tuple(modes), x  # type: ignore[return-value]
        velocity_index, sigma = (3, self.sigma_theta) if which == 0 else (1, self.sigma_y)
        x[velocity_index] = 0.0
        modes[which] = 0
        need = self.solve(t, x, tuple(modes), relay)[1 + which]  # type: ignore[arg-type]
        if abs(need) > sigma or mode[which] == 0:
            modes[which] = 1 if need > 0 else -1
        return tuple(modes), x  # type: ignore[return-value]

    def initial_mode(self, t: float, x: np.ndarray, relay: int) -> tuple[int, int, int]:
        pen = x[0] - self.y_imp
        contact = int(pen > 0 and self.k_imp * pen + self.c_imp * x[1] > 0)
        mode = [int(np.sign(x[3])), int(np.sign(x[1])), contact]
        for axis, sigma in ((0, self.sigma_theta), (1, self.sigma_y)):
            if mode[axis] == 0:
                need = self.solve(t, x, tuple(mode), relay)[1 + axis]  # type: ignore[arg-type]
                if abs(need) > sigma:
                    mode[axis] = 1 if need > 0 else -1
        return tuple(mode)  # type: ignore[return-value]


def reference_simulate(
    model: RigModel,
    edge_times: np.ndarray,
    edge_levels: np.ndarray,
    duration: float,
    sample_times: np.ndarray,
    initial: np.ndarray,
    method: str = "DOP853",
    rtol: float = 1e-11,
    atol: float = 1e-13,
) -> np.ndarray:
    """States at `sample_times`, integrated piecewise over the same relay edges."""
    ref = ReferenceModel(model)
    x = np.array(initial, dtype=float)
    out = np.full((len(sample_times), 5), np.nan)
    edge_times = np.asarray(edge_times, float)
    inside = edge_times < duration
    edge_times, edge_levels = edge_times[inside], np.asarray(edge_levels)[inside]
    boundaries = np.append(edge_times[1:], duration)
    t = 0.0
    for index, t_end in enumerate(boundaries):
        relay = int(edge_levels[index])
        if not relay:
            x[4] = 0.0
        mode = ref.initial_mode(t, x, relay)
        while t < t_end:
            sol = solve_ivp(
                lambda tt, xx, m=mode, r=relay: ref.solve(tt, xx, m, r)[0],
                (t, t_end),
                x,
                method=method,
                rtol=rtol,
                atol=atol,
                dense_output=True,
                events=ref.guards(mode, relay),
            )
            t_stop = sol.t[-1]
            # A sample exactly at an edge keeps the state before it, as the kernel does.
            mask = (sample_times >= t) & (sample_times <= t_stop) & np.isnan(out[:, 0])
            if mask.any():
                out[mask] = sol.sol(sample_times[mask]).T
            x = sol.y[:, -1].copy()
            t = t_stop
            if sol.status == 1:
                which = next(k for k, te in enumerate(sol.t_events) if len(te))
                mode, x = ref.next_mode(t, x, mode, which, relay)
    return out
