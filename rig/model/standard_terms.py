"""The terms of docs/model.md beyond the core: springs, viscous damping, the Gaussian-inductance
solenoid (force and motional EMF), the winding resistance and the mains supply."""

from __future__ import annotations

import math

from rig.config.rig import RigConfig
from rig.model.parameters import Parameter
from rig.model.terms import DynamicsTerm, term_function

Y, YDOT, THETA, THETADOT, CURRENT = 0, 1, 2, 3, 4
QY, QTHETA, VOLTAGE, INDUCTANCE = 0, 1, 2, 3


@term_function
def _linear_spring(t, x, relay, p, out):
    out[QY] -= p[0] * x[Y]


@term_function
def _viscous_y(t, x, relay, p, out):
    out[QY] -= p[0] * x[YDOT]


@term_function
def _viscous_theta(t, x, relay, p, out):
    out[QTHETA] -= p[0] * x[THETADOT]


@term_function
def _gaussian_solenoid(t, x, relay, p, out):
    l0, area, width, gap_at_rest = p[0], p[1], p[2], p[3]
    gap = gap_at_rest - x[Y]
    bump = area / (width * math.sqrt(math.pi / 2.0)) * math.exp(-2.0 * (gap / width) ** 2)
    dl_dy = bump * 4.0 * gap / (width * width)  # dL/dy = -dL/ds
    current = x[CURRENT]
    out[QY] += 0.5 * current * current * dl_dy
    out[VOLTAGE] -= dl_dy * x[YDOT] * current
    out[INDUCTANCE] += l0 + bump


@term_function
def _resistance(t, x, relay, p, out):
    out[VOLTAGE] -= p[0] * x[CURRENT]


@term_function
def _mains_supply(t, x, relay, p, out):
    out[VOLTAGE] += relay * p[0] * math.sin(2.0 * math.pi * p[1] * t + p[2])


def standard_terms(config: RigConfig) -> list[tuple[DynamicsTerm, dict[str, float]]]:
    """The docs/model.md terms with their values taken from a rig config."""
    s, f, c, sol = config.support, config.friction, config.circuit, config.solenoid
    return [
        (
            DynamicsTerm(
                "spring",
                "spring",
                (Parameter("stiffness", "N/m", 277.8, 1.0, 1e5, "k, support springs"),),
                "linear support springs about the static equilibrium",
                function=_linear_spring,
            ),
            {"stiffness": s.stiffness},
        ),
        (
            DynamicsTerm(
                "viscous_y",
                "friction",
                (Parameter("c", "N s/m", 0.2793, 0.0, 100.0, "cy, support viscous damping"),),
                "linear damping of the support",
                function=_viscous_y,
            ),
            {"c": f.c_y},
        ),
        (
            DynamicsTerm(
                "viscous_theta",
                "friction",
                (Parameter("c", "N m s/rad", 0.902e-5, 0.0, 1.0, "cθ, shaft viscous damping"),),
                "linear damping of the pendulum shaft",
                function=_viscous_theta,
            ),
            {"c": f.c_theta},
        ),
        (
            DynamicsTerm(
                "solenoid",
                "solenoid",
                (
                    Parameter("l0", "H", 1.9e-3, 1e-6, 1.0, "L0, inductance far out"),
                    Parameter("a", "H m", 3.04e-4, 0.0, 1.0, "A, Gaussian area", uncertain=True),
                    Parameter("b", "m", 0.0373, 1e-4, 0.5, "B, Gaussian width", uncertain=True),
                    Parameter(
                        "gap_at_rest", "m", 0.0344, 0.0, 0.1, "s0, gap at y = 0", uncertain=True
                    ),
                ),
                "L(s) = L0 + A/(B√(π/2)) exp(−2(s/B)²); force ½i²dL/dy, EMF (dL/dy)ẏi",
                function=_gaussian_solenoid,
            ),
            {"l0": sol.l0, "a": sol.a, "b": sol.b, "gap_at_rest": sol.gap_at_rest},
        ),
        (
            DynamicsTerm(
                "circuit",
                "circuit",
                (Parameter("resistance", "Ω", 0.582, 1e-3, 1e4, "R", uncertain=True),),
                "winding and wiring resistance",
                function=_resistance,
            ),
            {"resistance": c.resistance},
        ),
        (
            DynamicsTerm(
                "supply",
                "circuit",
                (
                    Parameter("voltage", "V", 14.0, 0.0, 60.0, "Vs, amplitude"),
                    Parameter("frequency", "Hz", 50.0, 1.0, 1000.0, "mains frequency"),
                    Parameter("phase", "rad", 0.0, -math.pi, math.pi, "mains phase at t = 0"),
                ),
                "V(t) = Vs sin(2πft + phase) while the relay conducts",
                function=_mains_supply,
            ),
            {"voltage": c.supply_voltage, "frequency": c.mains_frequency, "phase": 0.0},
        ),
    ]
