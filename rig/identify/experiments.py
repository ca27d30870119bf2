"""The identification experiments of thesis 6.2.2 and what each fits.

- free-decay: support clamped (y ≡ 0), the pendulum released and left to swing down. Fits the
  shaft's viscous and Coulomb friction (cθ, σθ). Without a rig config it is a plain compound
  pendulum from any rig: then the natural frequency is fitted too, and the losses are
  reported per unit inertia (the only thing a swinging pendulum can tell).
- free-vibration: pendulums removed, the support released from high up. Fits the spring
  stiffness and the support's viscous and Coulomb friction (k, cy, σy); the masses are taken
  from the config (free vibration only tells k/M).
- driven: the coupled rig under switching. Fits what docs/model.md says is unknown about the
  solenoid and circuit (R, A, s0) and each session's own mains phase at its t = 0 (a
  recording starts anywhere in the mains cycle) and mains frequency (the grid's is within
  about 0.1 Hz of nominal and wanders over minutes; 0.03 Hz off turns the phase by 1.5 rad
  over 8 s, more than the fit can absorb).
Every experiment also fits each session's sensor offsets (the encoder's zero is wherever its
magnet sits; the laser's zero is wherever it was set), and each window's initial state."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.config.rig import RigConfig
from rig.identify.effects.configured import config_effects, rig_model
from rig.model import RigModel, Tolerances

STATE_INDICES = {"free-decay": (2, 3), "free-vibration": (0, 1), "driven": (0, 1, 2, 3)}
SIGNALS = {"free-decay": ("angle",), "free-vibration": ("displacement",),
           "driven": ("angle", "displacement")}
DEFAULT_FREE = {
    "free-decay": ("viscous_theta.c", "coulomb.sigma_theta"),
    "free-vibration": ("spring.stiffness", "viscous_y.c", "coulomb.sigma_y"),
    "driven": ("solenoid.a",),
}
# Values each session has its own of, fitted per session: the mains phase at the session's
# t = 0 (a recording starts anywhere in the mains cycle, so two sessions never share it) and
# the mains frequency (the grid's, on the session's clock, during that session).
PER_SESSION = {"free-decay": (), "free-vibration": (),
               "driven": ("supply.phase", "supply.frequency")}
# The mains frequency turns the phase by 2π·Δf·t: its finite-difference step is the one that
# turns it by this much at the session's end (a step relative to 50 Hz would turn it by
# radians).
MAINS_PHASE_STEP = 1e-3  # [rad]


def session_step(name: str, duration_s: float) -> float:
    """The finite-difference step of a session's own `name` over `duration_s` (0: relative)."""
    if name == "supply.frequency":
        return MAINS_PHASE_STEP / (2 * math.pi * max(duration_s, 1e-3))
    return 0.0


PLAIN_FREE = ("gravity.g", "viscous_theta.c", "coulomb.sigma_theta")
# Without mains the solution is smooth between friction events: longer steps are as exact.
FREE_TOLERANCES = Tolerances(rtol=1e-8, atol=1e-9, max_step=0.01)
# Driven windows: rtol 1e-7 keeps the integrator's error (1e-8 m, 1e-7 rad over a window,
# against DOP853) a hundredth of the laser's noise and of the finite-difference steps, at
# three quarters of the cost of the simulator's default 1e-8.
DRIVEN_TOLERANCES = Tolerances(rtol=1e-7, atol=1e-8, max_step=0.01)


@dataclass(frozen=True)
class PlainPendulum:
    """A single compound pendulum with no rig config: a rig model with one bob (the other
    negligible, φ = 0) whose equivalent length is chosen from the measured frequency, so
    g·m l/ΣJ is the squared natural frequency. Only ratios to the inertia are identifiable;
    the report gives them per unit inertia."""

    length: float  # [m] the reference bob's distance from the pivot
    mass: float = 0.1  # [kg]
    minor_mass: float = 1e-4  # [kg] the model's second bob (its bounds forbid 0)
    minor_length: float = 1e-3  # [m]

    @classmethod
    def for_frequency(cls, omega: float) -> PlainPendulum:
        """Reference length that keeps g near 9.81 m/s² for this ω0 [rad/s] (within the
        model's bounds: 1 mm ≤ l ≤ 0.5 m)."""
        return cls(length=float(np.clip(9.81 / max(omega, 1e-3) ** 2, 1e-3, 0.5)))

    @property
    def inertia(self) -> float:
        """ΣJ [kg m²] of the reference model."""
        return self.mass * self.length**2 + self.minor_mass * self.minor_length**2

    @property
    def moment(self) -> float:
        """m l summed [kg m]."""
        return self.mass * self.length + self.minor_mass * self.minor_length

    def gravity_for(self, omega: float) -> float:
        return omega**2 * self.inertia / self.moment

    def natural_frequency(self, gravity: float) -> float:
        """[Hz] of small swings."""
        return math.sqrt(gravity * self.moment / self.inertia) / (2 * math.pi)

    def model(self, omega: float) -> RigModel:
        base = RigModel.from_config(RigConfig()).clamped("support")
        return base.with_values({
            "pendulums.m1": self.mass, "pendulums.l1": self.length, "pendulums.j1": 0.0,
            "pendulums.m2": self.minor_mass, "pendulums.l2": self.minor_length,
            "pendulums.j2": 0.0, "pendulums.subtended_angle": 0.0,
            "gravity.g": float(np.clip(self.gravity_for(omega), 1.0, 20.0)),
            "viscous_theta.c": 0.0, "coulomb.sigma_theta": 0.0,
        })


@dataclass(frozen=True)
class Setup:
    experiment: str
    model: RigModel  # the base model of the set-up (clamped, pendulums removed, ...)
    free: tuple[str, ...]  # model parameters fitted from the start
    per_session: tuple[str, ...]  # model parameters fitted per session from the start
    signals: tuple[str, ...]
    state_indices: tuple[int, ...]
    window_s: float
    tolerances: Tolerances
    plain: PlainPendulum | None = None
    effects: tuple[str, ...] = ()  # the config's effects (an earlier identification's), in order


def base_model(experiment: str, config: RigConfig) -> RigModel:
    model = rig_model(config)
    if experiment == "free-decay":
        return model.clamped("support")
    if experiment == "free-vibration":
        return model.without_pendulums()
    if experiment == "driven":
        return model
    raise ValueError(f"unknown experiment {experiment!r}; known: {tuple(STATE_INDICES)}")


def make_setup(experiment: str, config: RigConfig | None, window_s: float,
               plain_omega: float | None = None, free: tuple[str, ...] = (),
               fixed: tuple[str, ...] = (), values: dict[str, float] | None = None) -> Setup:
    """The set-up of an experiment. `config` None means a plain pendulum (free decay only),
    built for the small-swing frequency `plain_omega` [rad/s] measured from the data."""
    plain = None
    if config is None:
        if experiment != "free-decay":
            raise ValueError(f"{experiment} needs a rig config (--rig); only a free decay "
                             "can be identified without one")
        if plain_omega is None:
            raise ValueError("a plain pendulum needs a first estimate of its frequency")
        plain = PlainPendulum.for_frequency(plain_omega)
        model = plain.model(plain_omega)
        chosen = PLAIN_FREE
    else:
        model = base_model(experiment, config)
        chosen = (*DEFAULT_FREE[experiment], *informed_effect_parameters(experiment, config))
    if values:
        model = model.with_values(values)
    own = PER_SESSION[experiment] if plain is None else ()
    per_session = tuple(n for n in own if n not in fixed)
    names = tuple(dict.fromkeys(n for n in (*chosen, *free) if n not in fixed
                                and n not in own))
    unknown = [n for n in (*names, *per_session) if n not in model.parameters]
    if unknown:
        raise ValueError(f"cannot fit {unknown}: not parameters of the {experiment} model")
    tolerances = DRIVEN_TOLERANCES if experiment == "driven" else FREE_TOLERANCES
    effects = () if config is None else tuple(e.name for e in config.effects)
    return Setup(experiment, model, names, per_session, SIGNALS[experiment],
                 STATE_INDICES[experiment], window_s, tolerances, plain, effects)


def informed_effect_parameters(experiment: str, config: RigConfig) -> tuple[str, ...]:
    """The parameters of the config's effects (from an earlier identification) that this
    experiment can tell: an effect's own parameters are fitted again where it can show."""
    return tuple(effect.qualified(p.name) for effect, _ in config_effects(config)
                 if experiment in effect.experiments for p in effect.own_parameters)
