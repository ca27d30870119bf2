"""`RigModel`: the core mechanics' parameters plus a list of terms, with named values.

Values are addressed by qualified names, `group.parameter` for the core (e.g.
`pendulums.m1`, `coulomb.sigma_theta`, `stop.position`) and `term.parameter` for terms (e.g.
`circuit.resistance`, `supply.voltage`). Models are immutable; `with_values` makes a copy."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rig.config.rig import RigConfig
from rig.model import integrator as core_layout
from rig.model.parameters import Parameter
from rig.model.standard_terms import standard_terms
from rig.model.terms import DynamicsTerm, RelayTerm, SensorTerm, Term, compose_dynamics

CORE_PARAMETERS: dict[str, Parameter] = {
    f"{group}.{p.name}": p
    for group, params in {
        "pendulums": (
            Parameter("m1", "kg", 0.0178, 1e-4, 1.0, "mass of pendulum 1"),
            Parameter("m2", "kg", 0.01926, 1e-4, 1.0, "mass of pendulum 2"),
            Parameter("l1", "m", 0.034, 1e-3, 0.5, "pivot to CoM 1"),
            Parameter("l2", "m", 0.038, 1e-3, 0.5, "pivot to CoM 2"),
            Parameter("j1", "kg m²", 1.6314e-5, 0.0, 1e-2, "inertia of 1 about its CoM"),
            Parameter("j2", "kg m²", 1.8073e-5, 0.0, 1e-2, "inertia of 2 about its CoM"),
            Parameter("subtended_angle", "rad", math.radians(45), 0.0, math.pi, "2φ"),
        ),
        "support": (
            Parameter("mass_support", "kg", 1.612, 1e-3, 50.0, "Mp"),
            Parameter("mass_conductor", "kg", 0.376, 0.0, 10.0, "Mb"),
        ),
        "gravity": (Parameter("g", "m/s²", 9.81, 1.0, 20.0, "gravity"),),
        "coulomb": (
            Parameter(
                "sigma_theta", "N m", 4.2e-5, 0.0, 1.0, "σθ, dry friction torque", uncertain=True
            ),
            Parameter("sigma_y", "N", 0.195, 0.0, 50.0, "σy, dry friction force"),
        ),
        "stop": (
            Parameter("position", "m", 0.0224, 1e-4, 0.05, "y_imp", uncertain=True),
            Parameter("stiffness", "N/m", 2e5, 0.0, 1e9, "k_imp (0: no stop)", uncertain=True),
            Parameter("damping", "N s/m", 60.0, 0.0, 1e6, "c_imp", uncertain=True),
        ),
    }.items()
    for p in params
}


# Where each model value is set in a rig config, as the config's dotted field: the inverse of
# `RigModel.from_config` (and of `standard_terms`), for writing a fitted model back as a
# config. The supply's phase is each session's own and has no field.
CONFIG_FIELDS: dict[str, str] = {
    **{f"pendulums.{n}": f"pendulums.{n}" for n in ("m1", "m2", "l1", "l2", "j1", "j2")},
    "pendulums.subtended_angle": "pendulums.subtended_angle_deg",
    "support.mass_support": "support.mass_support",
    "support.mass_conductor": "support.mass_conductor",
    "gravity.g": "gravity",
    "coulomb.sigma_theta": "friction.sigma_theta",
    "coulomb.sigma_y": "friction.sigma_y",
    **{f"stop.{n}": f"stop.{n}" for n in ("position", "stiffness", "damping")},
    "spring.stiffness": "support.stiffness",
    "viscous_y.c": "friction.c_y",
    "viscous_theta.c": "friction.c_theta",
    **{f"solenoid.{n}": f"solenoid.{n}" for n in ("l0", "a", "b", "gap_at_rest")},
    "circuit.resistance": "circuit.resistance",
    "supply.voltage": "circuit.supply_voltage",
    "supply.frequency": "circuit.mains_frequency",
}
DEGREES = {"pendulums.subtended_angle"}  # model values in radians that a config has in degrees


def config_with_values(config: RigConfig, values: Mapping[str, float]) -> RigConfig:
    """`config` with the model values `values` (by model name, e.g. `viscous_theta.c`)
    written into their fields (`CONFIG_FIELDS`), validated as a file would be."""
    data = config.model_dump()
    for name, value in values.items():
        section, _, field_name = CONFIG_FIELDS[name].rpartition(".")
        converted = math.degrees(value) if name in DEGREES else float(value)
        (data[section] if section else data)[field_name] = converted
    return RigConfig.model_validate(data)


@dataclass(frozen=True)
class RigModel:
    terms: tuple[Term, ...]
    values: Mapping[str, float]
    name: str = "rig"
    # Coulomb regularisation velocities [rad/s, m/s]; 0 means exact stick-slip events.
    friction_regularisation: tuple[float, float] = (0.0, 0.0)
    # Identification set-ups: "support" clamps y ≡ 0 (pendulum free decay), "pendulum"
    # holds θ (support free vibration with the pendulums removed: set their masses to 0).
    clamp: str = "none"

    _cache: dict[str, object] = field(default_factory=dict, compare=False, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, config: RigConfig, extra_terms: Iterable[Term] = ()) -> RigModel:
        p, s, f, st = config.pendulums, config.support, config.friction, config.stop
        values: dict[str, float] = {
            "pendulums.m1": p.m1,
            "pendulums.m2": p.m2,
            "pendulums.l1": p.l1,
            "pendulums.l2": p.l2,
            "pendulums.j1": p.j1,
            "pendulums.j2": p.j2,
            "pendulums.subtended_angle": math.radians(p.subtended_angle_deg),
            "support.mass_support": s.mass_support,
            "support.mass_conductor": s.mass_conductor,
            "gravity.g": config.gravity,
            "coulomb.sigma_theta": f.sigma_theta,
            "coulomb.sigma_y": f.sigma_y,
            "stop.position": st.position,
            "stop.stiffness": st.stiffness,
            "stop.damping": st.damping,
        }
        terms: list[Term] = []
        for term, term_values in standard_terms(config):
            terms.append(term)
            values.update({f"{term.name}.{k}": v for k, v in term_values.items()})
        model = cls(tuple(terms), values, name=config.name)
        for term in extra_terms:
            model = model.with_term(term)
        return model

    def with_term(self, term: Term, values: Mapping[str, float] | None = None) -> RigModel:
        """A copy with one more term; its parameters take `values` (local names) or defaults."""
        if any(t.name == term.name for t in self.terms):
            raise ValueError(f"the model already has a term named {term.name!r}")
        given = dict(values or {})
        unknown = set(given) - {p.name for p in term.parameters}
        if unknown:
            raise ValueError(f"term {term.name}: unknown parameter(s) {sorted(unknown)}")
        new_values = dict(self.values)
        for parameter in term.parameters:
            new_values[term.qualified(parameter)] = float(
                given.get(parameter.name, parameter.default)
            )
        return self._copy(terms=(*self.terms, term), values=new_values)

    def without_term(self, name: str) -> RigModel:
        term = self.term(name)
        values = {k: v for k, v in self.values.items() if not k.startswith(f"{name}.")}
        terms = tuple(t for t in self.terms if t is not term)
        return self._copy(terms=terms, values=values)

    def with_values(self, updates: Mapping[str, float] | None = None, **kw: float) -> RigModel:
        """A copy with some values changed, by qualified name (`with_values({"stop.position":
        0.01})`); keyword form uses `__` for the dot (`circuit__resistance=1.2`)."""
        merged = dict(updates or {})
        merged.update({k.replace("__", "."): v for k, v in kw.items()})
        table = self.parameters
        for key, value in merged.items():
            if key not in table:
                raise KeyError(f"unknown model parameter {key!r}; known: {sorted(table)}")
            table[key].check(key, float(value))
        values = dict(self.values)
        values.update({k: float(v) for k, v in merged.items()})
        return self._copy(values=values)

    def with_voltage(self, volts: float) -> RigModel:
        return self.with_values({"supply.voltage": volts})

    def with_friction_regularisation(self, eps_theta: float, eps_y: float) -> RigModel:
        return self._copy(friction_regularisation=(eps_theta, eps_y))

    def clamped(self, what: str) -> RigModel:
        """The model of an identification set-up: "support" (y ≡ 0), "pendulum" (θ held)
        or "none"."""
        if what not in ("none", "support", "pendulum"):
            raise ValueError(f"clamp must be 'none', 'support' or 'pendulum', not {what!r}")
        return self._copy(clamp=what)

    def without_pendulums(self) -> RigModel:
        """Pendulums dismounted (thesis 6.2.2, support free vibration)."""
        gone = {f"pendulums.{k}": 0.0 for k in ("m1", "m2", "j1", "j2")}
        return self._copy(values={**self.values, **gone}).clamped("pendulum")

    def _copy(self, **changes: object) -> RigModel:
        fields = {
            "terms": self.terms,
            "values": self.values,
            "name": self.name,
            "friction_regularisation": self.friction_regularisation,
            "clamp": self.clamp,
        }
        fields.update(changes)
        return RigModel(**fields)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ description
    @property
    def parameters(self) -> dict[str, Parameter]:
        """Every parameter by qualified name (core first, then terms in order)."""
        table = dict(CORE_PARAMETERS)
        for term in self.terms:
            for parameter in term.parameters:
                table[term.qualified(parameter)] = parameter
        return table

    def term(self, name: str) -> Term:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"no term named {name!r}; terms: {[t.name for t in self.terms]}")

    @property
    def dynamics_terms(self) -> tuple[DynamicsTerm, ...]:
        return tuple(t for t in self.terms if isinstance(t, DynamicsTerm))

    @property
    def relay_terms(self) -> tuple[RelayTerm, ...]:
        return tuple(t for t in self.terms if isinstance(t, RelayTerm))

    @property
    def sensor_terms(self) -> tuple[SensorTerm, ...]:
        return tuple(t for t in self.terms if isinstance(t, SensorTerm))

    def term_values(self, term: Term) -> np.ndarray:
        return np.array([self.values[term.qualified(p)] for p in term.parameters], dtype=float)

    # ------------------------------------------------------------------ numeric views
    @cached_property
    def core_vector(self) -> np.ndarray:
        v = self.values
        m1, m2, l1, l2 = (v[f"pendulums.{k}"] for k in ("m1", "m2", "l1", "l2"))
        core = np.zeros(core_layout.CORE_SIZE)
        core[core_layout.M1L1] = m1 * l1
        core[core_layout.M2L2] = m2 * l2
        core[core_layout.PHI] = v["pendulums.subtended_angle"] / 2
        core[core_layout.SUM_M] = m1 + m2 + v["support.mass_support"] + v["support.mass_conductor"]
        core[core_layout.SUM_J] = (
            v["pendulums.j1"] + v["pendulums.j2"] + m1 * l1 * l1 + m2 * l2 * l2
        )
        core[core_layout.GRAVITY] = v["gravity.g"]
        core[core_layout.SIGMA_THETA] = v["coulomb.sigma_theta"]
        core[core_layout.SIGMA_Y] = v["coulomb.sigma_y"]
        core[core_layout.STOP_Y] = v["stop.position"]
        core[core_layout.STOP_K] = v["stop.stiffness"]
        core[core_layout.STOP_C] = v["stop.damping"]
        core[core_layout.EPS_THETA], core[core_layout.EPS_Y] = self.friction_regularisation
        core[core_layout.CLAMP_Y] = float(self.clamp == "support")
        core[core_layout.CLAMP_THETA] = float(self.clamp == "pendulum")
        if self.clamp == "pendulum":  # the pendulum axis has no inertia left to divide by
            core[core_layout.SUM_J] = max(core[core_layout.SUM_J], 1.0)
        return core

    @cached_property
    def term_vector(self) -> np.ndarray:
        parts = [self.term_values(t) for t in self.dynamics_terms]
        return np.ascontiguousarray(np.concatenate(parts) if parts else np.zeros(0))

    @property
    def compiled_terms(self):  # numba first-class function with TERM_SIGNATURE
        if "terms" not in self._cache:
            self._cache["terms"] = compose_dynamics(self.dynamics_terms)
        return self._cache["terms"]

    # ------------------------------------------------------------------ physics helpers
    @property
    def hanging_angle(self) -> float:
        """θ where the pair hangs at rest (Ds = 0): not 0 when m1 l1 ≠ m2 l2."""
        c = self.core_vector
        a, b, phi = c[core_layout.M1L1], c[core_layout.M2L2], c[core_layout.PHI]
        return math.atan2(-(a - b) * math.sin(phi), (a + b) * math.cos(phi))

    def rest_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.hanging_angle, 0.0, 0.0])

    def mechanical_energy(self, state: np.ndarray) -> np.ndarray:
        """T + V of the mechanics (springs about equilibrium, gravity of the pendulums) [J];
        with every loss and input off it is conserved. `state` has shape (..., 5). The stop's
        stored elastic energy is not included."""
        c = self.core_vector
        y, yd, th, thd = state[..., 0], state[..., 1], state[..., 2], state[..., 3]
        phi = c[core_layout.PHI]
        ds = c[core_layout.M1L1] * np.sin(th + phi) + c[core_layout.M2L2] * np.sin(th - phi)
        dc = c[core_layout.M1L1] * np.cos(th + phi) + c[core_layout.M2L2] * np.cos(th - phi)
        k = self.values.get("spring.stiffness", 0.0)
        kinetic = (
            0.5 * c[core_layout.SUM_M] * yd**2 + 0.5 * c[core_layout.SUM_J] * thd**2 + ds * yd * thd
        )
        return kinetic + 0.5 * k * y**2 - c[core_layout.GRAVITY] * dc
