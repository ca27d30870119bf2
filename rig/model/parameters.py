"""A named physical parameter with its unit and bounds: what terms declare and what the
identification work fits."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Parameter:
    name: str  # local name inside its group or term, e.g. "stiffness"
    unit: str  # SI unit, e.g. "N/m"
    default: float
    lower: float  # physical bounds (inclusive) used to validate values and bound fits
    upper: float
    description: str = ""
    uncertain: bool = False  # True where docs/model.md says the value is not known

    def check(self, qualified_name: str, value: float) -> None:
        if not (self.lower <= value <= self.upper):
            raise ValueError(
                f"parameter {qualified_name} = {value!r} {self.unit} is outside its bounds "
                f"[{self.lower}, {self.upper}] {self.unit}"
            )
