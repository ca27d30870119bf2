"""The solenoid beyond the Gaussian inductance of docs/model.md: saturation and eddy currents."""

from __future__ import annotations

import math

from rig.identify.effects.base import DRIVEN_ONLY, Effect, standard_parameters
from rig.model import DynamicsTerm, Parameter, term_function
from rig.model.standard_terms import CURRENT, INDUCTANCE, QY, VOLTAGE, YDOT, Y


@term_function
def _saturating_solenoid(t, x, relay, p, out):
    # Flux linkage λ = L0 i + G(y) f(i), f(i) = i/√(1+κi²): the Gaussian part G saturates.
    # Co-energy gives the force G'(y)∫f di = G'(y) i²/(√(1+κi²)+1); the circuit sees
    # L0 + G f'(i) = L0 + G (1+κi²)^(-3/2) and the motional EMF G'(y) ẏ f(i). κ = 0 is the
    # standard model (docs/model.md §4).
    l0, area, width, gap_at_rest, kappa = p[0], p[1], p[2], p[3], p[4]
    gap = gap_at_rest - x[Y]
    bump = area / (width * math.sqrt(math.pi / 2.0)) * math.exp(-2.0 * (gap / width) ** 2)
    dl_dy = bump * 4.0 * gap / (width * width)
    current = x[CURRENT]
    root = math.sqrt(1.0 + kappa * current * current)
    out[QY] += dl_dy * current * current / (root + 1.0)
    out[VOLTAGE] -= dl_dy * x[YDOT] * current / root
    out[INDUCTANCE] += l0 + bump / (root * root * root)


@term_function
def _eddy_braking(t, x, relay, p, out):
    out[QY] -= p[0] * x[CURRENT] * x[CURRENT] * x[YDOT]


MAGNETIC_SATURATION = Effect(
    name="magnetic_saturation",
    term=DynamicsTerm(
        "solenoid", "solenoid",
        (
            *standard_parameters("solenoid"),
            Parameter("saturation", "1/A²", 0.0, 0.0, 10.0,
                      "κ = 1/i_sat², how fast the iron saturates"),
        ),
        "Gaussian inductance whose position-dependent part saturates with current",
        function=_saturating_solenoid,
    ),
    experiments=DRIVEN_ONLY,
    null={"saturation": 0.0},
    probe={"saturation": 1e-3},
    replaces="solenoid",
    description="the iron saturates: force and inductance grow less than i² at high current",
)

EDDY_BRAKING = Effect(
    name="eddy_braking",
    term=DynamicsTerm(
        "eddy_braking", "solenoid",
        (Parameter("coefficient", "N s/(m A²)", 0.0, 0.0, 10.0,
                   "eddy-current drag on the moving conductor per i²"),),
        "eddy currents in the moving conductor: Qy −= ke i² ẏ", function=_eddy_braking,
    ),
    experiments=DRIVEN_ONLY,
    null={"coefficient": 0.0},
    probe={"coefficient": 1e-3},
    description="eddy-current loss: a drag on the conductor that grows with the field",
)

SOLENOID_EFFECTS = (MAGNETIC_SATURATION, EDDY_BRAKING)
