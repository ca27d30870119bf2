"""The library of physical effects real rigs have, each a model term with declared parameters
(see README.md in rig/identify for the table), plus a generic dictionary."""

from __future__ import annotations

from rig.identify.effects.base import (
    EXPERIMENTS,
    Effect,
    SignalRanges,
    is_dynamics,
    is_relay,
    is_sensor,
)
from rig.identify.effects.circuit import CIRCUIT_EFFECTS
from rig.identify.effects.friction import FRICTION_EFFECTS
from rig.identify.effects.generic import FEATURE_FORMULAS, GENERIC_EFFECTS
from rig.identify.effects.relay import RELAY_EFFECTS
from rig.identify.effects.sensor import SENSOR_EFFECTS
from rig.identify.effects.solenoid import SOLENOID_EFFECTS
from rig.identify.effects.spring import SPRING_EFFECTS
from rig.identify.effects.stop import STOP_EFFECTS

PHYSICAL_EFFECTS: tuple[Effect, ...] = (
    *FRICTION_EFFECTS, *SOLENOID_EFFECTS, *CIRCUIT_EFFECTS, *RELAY_EFFECTS, *SPRING_EFFECTS,
    *STOP_EFFECTS, *SENSOR_EFFECTS,
)
LIBRARY: dict[str, Effect] = {e.name: e for e in (*PHYSICAL_EFFECTS, *GENERIC_EFFECTS)}


def effects_for(experiment: str, generic: bool = False) -> tuple[Effect, ...]:
    """The physical (or the generic) candidates that can show in an experiment."""
    if experiment not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {EXPERIMENTS}, not {experiment!r}")
    pool = GENERIC_EFFECTS if generic else PHYSICAL_EFFECTS
    return tuple(e for e in pool if experiment in e.experiments)


def parse_effect_spec(spec: str) -> tuple[Effect, dict[str, float]]:
    """`NAME` or `NAME:param=value,param=value` (local parameter names) -> the library effect
    and its values; the parameters not given keep their defaults."""
    name, _, arguments = spec.partition(":")
    name = name.strip()
    if name not in LIBRARY:
        raise ValueError(f"unknown effect {name!r}; the library has: {', '.join(LIBRARY)}")
    effect = LIBRARY[name]
    known = {p.name for p in effect.own_parameters}
    values: dict[str, float] = {}
    for pair in filter(None, (a.strip() for a in arguments.split(","))):
        key, sep, value = pair.partition("=")
        if not sep or key.strip() not in known:
            raise ValueError(f"effect {name}: expected param=value with param one of "
                             f"{sorted(known)}, got {pair!r}")
        try:
            values[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"effect {name}: {key.strip()} must be a number, got "
                             f"{value!r}") from None
    return effect, values


__all__ = [
    "EXPERIMENTS",
    "FEATURE_FORMULAS",
    "GENERIC_EFFECTS",
    "LIBRARY",
    "PHYSICAL_EFFECTS",
    "Effect",
    "SignalRanges",
    "effects_for",
    "is_dynamics",
    "is_relay",
    "is_sensor",
    "parse_effect_spec",
]
