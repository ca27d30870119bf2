"""A rig config written as TOML (tomlkit) in the layout of `configs/rig-*.toml`: the top-level
scalars, one table per section with each field's description as its comment (or a note the
writer gives instead), then `[[effects]]` and `[identification]`. What it writes loads back
with `load_rig_config` to an equal config."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import tomlkit
from pydantic import BaseModel
from tomlkit.items import Table

from rig.config.rig import RigConfig


def _description(model: type[BaseModel], name: str) -> str:
    field = model.model_fields[name]
    extra = field.json_schema_extra
    uncertain = isinstance(extra, dict) and extra.get("uncertain")
    text = field.description or ""
    return f"uncertain: {text}" if uncertain else text


def _table(data: Mapping[str, Any]) -> Table:
    """Nested plain data as a TOML table (sub-mappings as sub-tables)."""
    table = tomlkit.table()
    for key, value in data.items():
        table.add(key, _table(value) if isinstance(value, Mapping) else value)
    return table


def rig_config_toml(config: RigConfig, header: str = "",
                    notes: Mapping[str, str] | None = None) -> str:
    """`config` as TOML; `header` becomes the opening comment lines, `notes` (by dotted field,
    e.g. `solenoid.a`) replace the fields' descriptions as their comments."""
    notes = notes or {}
    document = tomlkit.document()
    for line in header.splitlines():
        document.add(tomlkit.comment(line))
    data = config.model_dump(exclude_none=True)
    for name, value in data.items():
        if not isinstance(value, dict | list | tuple):
            item = tomlkit.item(value)
            item.comment(notes.get(name, _description(RigConfig, name)))
            document.add(name, item)
    for name, value in data.items():
        section = getattr(config, name)
        if not isinstance(value, dict) or name == "identification":
            continue
        table = tomlkit.table()
        for key, field_value in value.items():
            item = tomlkit.item(field_value)
            comment = notes.get(f"{name}.{key}", _description(type(section), key))
            if comment:
                item.comment(comment)
            table.add(key, item)
        document.add(tomlkit.nl())
        document.add(name, table)
    if data.get("effects"):
        effects = tomlkit.aot()
        for entry in data["effects"]:
            table = tomlkit.table()
            table.add("name", entry["name"])
            parameters = tomlkit.inline_table()
            parameters.update(entry["parameters"])
            table.add("parameters", parameters)
            effects.append(table)
        document.add(tomlkit.nl())
        document.add("effects", effects)
    if "identification" in data:
        document.add(tomlkit.nl())
        document.add("identification", _table(data["identification"]))
    return tomlkit.dumps(document)
