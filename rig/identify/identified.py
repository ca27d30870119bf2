"""The identified model as a rig config, `DIR/rig.toml`, in the schema of `configs/rig-*.toml`:
what every command that takes a rig config takes (`rig simulate --config`, `rig sweep --rig`,
the twins' `[plant] rig_config`, a session's `rig_config`, `rig identify --rig` for the next
step).

- The fitted values in their fields, the effects kept (the config's own first, then those
  this step added, in order) with their fitted parameters in `[[effects]]`.
- `[identification]`: for each fitted value its standard error, unit, the step that set it,
  its experiment and sessions (`fitted`, by field: `solenoid.a`, `effects.NAME.PARAMETER`);
  the steps so far, each with its report and the fields it changed; `not_informed`, the
  fields no step could tell (they stay as in the config the first step started from); and
  each session's own values (mains phase and frequency, sensor zeros: `session_values`), so a
  session can be simulated as it ran (`rig simulate --session`).
- The same as comments on the fields, for a person reading the file.

Starting from a config an earlier step wrote keeps that step's values and records: a free
decay, a free vibration and a driven identification each inform their own parameters."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.config.rig import (
    EffectConfig,
    Fitted,
    IdentificationRecord,
    IdentificationStep,
    RigConfig,
    SessionValue,
)
from rig.config.writing import rig_config_toml
from rig.identify.effects import LIBRARY, Effect
from rig.identify.loop import Identification
from rig.model.rig_model import CONFIG_FIELDS, DEGREES, config_with_values

FILE_NAME = "rig.toml"


@dataclass(frozen=True)
class Written:
    """An identified config and what this step changed: field -> before (None: an effect
    this step added), after, stderr."""

    config: RigConfig
    changed: dict[str, dict[str, float | None]]

    @property
    def identification(self) -> IdentificationRecord:
        assert self.config.identification is not None
        return self.config.identification


def _kept_effects(result: Identification) -> list[Effect]:
    config = result.config
    assert config is not None
    earlier = [LIBRARY[entry.name] for entry in config.effects]
    return [*earlier, *(added.effect for added in result.after.effects)]


def _config_value(config: RigConfig, field: str) -> float | None:
    """A field's value in `config` (None: an effect it does not have)."""
    if field.startswith("effects."):
        _, name, local = field.split(".")
        entry = next((e for e in config.effects if e.name == name), None)
        if entry is None:
            return None
        return entry.parameters.get(local, LIBRARY[name].parameter(local).default)
    value: Any = config
    for part in field.split("."):
        value = getattr(value, part)
    return float(value)


def _all_fields(config: RigConfig) -> list[str]:
    fields = list(dict.fromkeys(CONFIG_FIELDS.values()))
    fields += [f"effects.{entry.name}.{p.name}" for entry in config.effects
               for p in LIBRARY[entry.name].own_parameters]
    return fields


def _relative_report(report: str, old_directory: Path | None, directory: Path) -> str:
    """An earlier step's report path, relative to the new file's folder."""
    if old_directory is None or Path(report).is_absolute():
        return report
    return os.path.relpath(old_directory / report, directory)


def identified_config(result: Identification, directory: Path,
                      started_from: Path | None) -> Written:
    """The config `result` leaves, to be written into `directory` (with its report.json);
    `started_from`: the file of the config the identification started from, if any."""
    base = result.config
    if base is None:
        raise ValueError("a plain pendulum (no --rig) has no rig config to write")
    experiment = result.study.setup.experiment
    sessions = tuple(run.name for run in result.study.runs)
    earlier = base.identification or IdentificationRecord()
    step = len(earlier.steps) + 1
    table = result.after.fit.table()
    model = result.final_model
    fitted = dict(earlier.fitted)
    session_values = dict(earlier.session_values)
    owners = {effect.qualified(p.name): (effect, p.name) for effect in _kept_effects(result)
              for p in effect.own_parameters}
    field_values: dict[str, float] = {}
    new_fields: list[str] = []
    own_tables = {**table, **result.after.heldout_sessions}
    for name, entry in own_tables.items():
        value, stderr, unit = float(entry["value"]), float(entry["stderr"]), str(entry["unit"])
        if "[" in name:  # a session's own value or a sensor zero
            session_values[name] = SessionValue(value=value, stderr=stderr, unit=unit,
                                                step=step)
            continue
        if name in CONFIG_FIELDS:
            field = CONFIG_FIELDS[name]
            field_values[name] = value
            if name in DEGREES:
                stderr, unit = math.degrees(stderr), "degrees"
        elif name in owners:
            effect, local = owners[name]
            field = f"effects.{effect.name}.{local}"
        else:
            continue  # no field in a rig config (one mains phase fitted for all sessions)
        fitted[field] = Fitted(stderr=stderr, unit=unit, step=step, experiment=experiment,
                               sessions=sessions)
        new_fields.append(field)
    effects = tuple(
        EffectConfig(name=effect.name, parameters={
            p.name: float(model.values[effect.qualified(p.name)])
            for p in effect.own_parameters})
        for effect in _kept_effects(result))
    config = config_with_values(base, field_values).model_copy(update={"effects": effects})
    old_directory = None if started_from is None else started_from.parent
    steps = tuple(s.model_copy(update={"report": _relative_report(s.report, old_directory,
                                                                  directory)})
                  for s in earlier.steps)
    this_step = IdentificationStep(
        experiment=experiment, sessions=sessions, report="report.json",
        started_from=(os.path.relpath(started_from, directory) if started_from is not None
                      else base.name),
        effects_added=tuple(added.effect.name for added in result.after.effects),
        changed=tuple(new_fields))
    identification = IdentificationRecord(
        steps=(*steps, this_step), fitted=fitted,
        not_informed=tuple(f for f in _all_fields(config) if f not in fitted),
        session_values=session_values)
    name = base.name if base.identification is not None else f"{base.name}, identified"
    config = RigConfig.model_validate({**config.model_dump(), "name": name,
                                       "identification": identification.model_dump()})
    changed = {field: {"before": _config_value(base, field),
                       "after": _config_value(config, field), "stderr": fitted[field].stderr}
               for field in new_fields}
    return Written(config, changed)


def _notes(identification: IdentificationRecord, started_from: str) -> dict[str, str]:
    notes = {}
    for field, entry in identification.fitted.items():
        if not field.startswith("effects."):
            notes[field] = (f"fitted ± {entry.stderr:.3g} {entry.unit} (step {entry.step}, "
                            f"{entry.experiment}: {', '.join(entry.sessions)})")
    for field in identification.not_informed:
        notes.setdefault(field, f"not informed: as in {started_from}")
    return notes


def write_identified_config(result: Identification, directory: Path, started_from: Path | None
                            ) -> Written:
    """Write `directory/rig.toml` (see the module docstring) and return what it holds."""
    written = identified_config(result, directory, started_from)
    identification = written.identification
    first = identification.steps[0].started_from
    header = (f"The rig as identified by `rig identify` (step {len(identification.steps)}; "
              "its report: report.json).\n"
              "Fitted values carry their standard error and origin in [identification.fitted]; "
              "the\nfields in [identification].not_informed are as in the config the first step "
              f"started from\n({first}). Every field: rig/config/rig.py.")
    path = directory / FILE_NAME
    path.write_text(rig_config_toml(written.config, header, _notes(identification, first)),
                    encoding="utf-8")
    return written
