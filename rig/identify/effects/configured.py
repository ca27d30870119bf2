"""The model a rig config describes, the one builder of "model + supply + effects" that every
command simulating the rig shares: `rig simulate`, `rig sweep`'s workers, the session's
metadata and the twins' plant.

The model is the config's parameters (`RigModel.from_config`), then its `[[effects]]` resolved
to the library's terms, in order, then where it runs: a supply voltage and a mains frequency
that override the config's, then effects added on top as `NAME[:param=value,...]` (the twins'
undeclared ones, `rig simulate --effect`).

Why here: `rig.config` and `rig.model` may not import `rig.identify` (the layering), and
the effect library lives in `rig.identify.effects`, which already stands on both the config
and the model. This package is the lowest layer that sees both the config, which names the
effects, and the library, which turns the names into terms; so it is also where a config's
effect names and parameter bounds are checked, with errors that name the file and the field
as the config loader's do. (When the effects' terms move into the model, this moves with
them.)"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rig.config.loading import ConfigError
from rig.config.rig import RigConfig, load_rig_config
from rig.identify.effects import LIBRARY, Effect, parse_effect_spec
from rig.model import RigModel


def effect_problems(config: RigConfig) -> list[str]:
    """What is wrong with the config's `[[effects]]`, one `field: problem` line each."""
    problems = []
    names = [entry.name for entry in config.effects]
    for k, entry in enumerate(config.effects):
        where = f"effects.{k}"
        if entry.name not in LIBRARY:
            problems.append(f"{where}.name: unknown effect {entry.name!r} (the library has: "
                            f"{', '.join(LIBRARY)})")
            continue
        if names.index(entry.name) != k:
            problems.append(f"{where}.name: {entry.name} is listed twice")
        effect = LIBRARY[entry.name]
        own = {p.name: p for p in effect.own_parameters}
        for local, value in entry.parameters.items():
            if local not in own:
                problems.append(f"{where}.parameters.{local}: not a parameter of {entry.name} "
                                f"(allowed: {', '.join(own) or 'none'})")
            elif not own[local].lower <= value <= own[local].upper:
                p = own[local]
                problems.append(f"{where}.parameters.{local}: {value!r} {p.unit} is outside "
                                f"its bounds (allowed: ≥ {p.lower} and ≤ {p.upper})")
    return problems


def check_effects(config: RigConfig, source: str) -> RigConfig:
    """`config` if its effects are the library's with parameters within bounds, else a
    ConfigError naming `source` and each bad field."""
    problems = effect_problems(config)
    if problems:
        lines = [f"{source}: {len(problems)} invalid field(s)", *(f"  {p}" for p in problems)]
        raise ConfigError("\n".join(lines))
    return config


def load_rig(path: str | Path) -> RigConfig:
    """Read a rig config (`configs/rig-*.toml`, or one `rig identify` wrote) and check its
    effects against the library."""
    return check_effects(load_rig_config(path), str(path))


def config_effects(config: RigConfig) -> list[tuple[Effect, dict[str, float]]]:
    """The config's effects as library effects and their values, in order."""
    check_effects(config, f"rig config {config.name!r}")
    return [(LIBRARY[entry.name], dict(entry.parameters)) for entry in config.effects]


def rig_model(config: RigConfig, supply_voltage: float | None = None,
              mains_frequency: float | None = None, effects: Sequence[str] = ()) -> RigModel:
    """The model of `config` with its effects, run at `supply_voltage` [V] and
    `mains_frequency` [Hz] if given, with the `effects` specs added last."""
    model = RigModel.from_config(config)
    for effect, values in config_effects(config):
        model = effect.apply(model, values)
    if supply_voltage is not None:
        model = model.with_voltage(supply_voltage)
    if mains_frequency is not None:
        model = model.with_values({"supply.frequency": mains_frequency})
    for spec in effects:
        effect, values = parse_effect_spec(spec)
        model = effect.apply(model, values)
    return model
