"""Load a TOML file into a pydantic model, with errors that name the file, the field and the
allowed range. Every config model derives from `StrictModel`, so unknown keys are errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

ModelT = TypeVar("ModelT", bound=BaseModel)


class StrictModel(BaseModel):
    """Base for all config sections: unknown keys are rejected, values are validated on
    assignment too, and instances are immutable once loaded."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class ConfigError(ValueError):
    """A config file that cannot be used; the message names the file and each bad field."""


def _describe_constraint(model: type[BaseModel], location: tuple[Any, ...]) -> str:
    """Find the allowed range of the field at `location` from its metadata, if it has one."""
    current: Any = model
    field = None
    for part in location:
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return ""
        field = fields[part]
        annotation = field.annotation
        current = annotation if isinstance(annotation, type) else None
    if field is None:
        return ""
    bounds = []
    for meta in field.metadata:
        for attr, symbol in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            value = getattr(meta, attr, None)
            if value is not None:
                bounds.append(f"{symbol} {value}")
    text = " and ".join(bounds)
    if field.description:
        text = f"{text}; {field.description}" if text else field.description
    return f" (allowed: {text})" if text else ""


def format_validation_error(error: ValidationError, model: type[BaseModel], source: str) -> str:
    lines = [f"{source}: {error.error_count()} invalid field(s)"]
    for item in error.errors():
        location = tuple(item["loc"])
        dotted = ".".join(str(part) for part in location) or "(top level)"
        if item["type"] == "extra_forbidden":
            lines.append(f"  {dotted}: unknown key (check the spelling; see the field list)")
            continue
        given = item.get("input")
        shown = "" if isinstance(given, dict) else f" (got {given!r})"
        constraint = _describe_constraint(model, location)
        lines.append(f"  {dotted}: {item['msg']}{shown}{constraint}")
    return "\n".join(lines)


def validate_config(model: type[ModelT], data: dict[str, Any], source: str) -> ModelT:
    """Validate a mapping against `model`; `source` names where it came from in errors."""
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise ConfigError(format_validation_error(error, model, source)) from None


def load_toml_config(path: str | Path, model: type[ModelT]) -> ModelT:
    """Read `path` as TOML and validate it against `model`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    text = path.read_text(encoding="utf-8")
    if not text.strip():  # a failed save, not a choice: defaults are written as a comment
        raise ConfigError(f"{path}: the file is empty (a config of all defaults can say so in "
                          "a comment)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML: {error}") from None
    return validate_config(model, data, str(path))
