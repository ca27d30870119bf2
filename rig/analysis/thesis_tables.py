"""The thesis's regime tables 6.1-6.3 (2φ = 25°, 45°, 90°; regimes seen per switching
frequency and supply voltage; blank cells are absent) and the scores of a regime map against
them: per cell the Jaccard overlap |found ∩ seen| / |found ∪ seen|, averaged over the cells the
thesis filled. The tables are package data, `thesis_tables.toml` beside this module (its
header describes the layout; docs/model.md §6 what they show)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.resources import as_file, files
from pathlib import Path
from typing import Annotated

from pydantic import Field, StringConstraints, model_validator

from rig.config.loading import ConfigError, StrictModel, load_toml_config

TABLES_FILE = files("rig.analysis") / "thesis_tables.toml"
_REGIME = "(OI|OII|RI|TC)"
# A cell: regimes joined by "/", or "" where the thesis left it blank.
Cell = Annotated[str, StringConstraints(pattern=rf"^({_REGIME}(/{_REGIME})*)?$")]


class _TableEntry(StrictModel):
    name: str = Field(description='the thesis\'s table number, e.g. "6.1"')
    subtended_angle_deg: float = Field(gt=0, lt=180, description="2φ [degrees]")
    voltages_v: list[Annotated[float, Field(gt=0)]] = Field(min_length=1)
    rows: dict[Annotated[float, Field(gt=0)], list[Cell]] = Field(
        min_length=1, description="switching frequency [Hz] -> one cell per voltage"
    )

    @model_validator(mode="after")
    def _one_cell_per_voltage(self) -> _TableEntry:
        for frequency, cells in self.rows.items():
            if len(cells) != len(self.voltages_v):
                raise ValueError(
                    f"row {frequency:g} Hz has {len(cells)} cells for "
                    f"{len(self.voltages_v)} voltages"
                )
        return self


class _TablesFile(StrictModel):
    table: list[_TableEntry] = Field(min_length=1)


CellKey = tuple[float, float, float]  # (subtended angle [deg], frequency [Hz], voltage [V])


@dataclass(frozen=True)
class ThesisTable:
    table: str  # "6.1", "6.2", "6.3"; or a measured map's name
    angle_deg: float
    cells: dict[tuple[float, float], frozenset[str]]  # (frequency, voltage) -> regimes seen
    source: str = "thesis"  # who saw them: the thesis, or a measured map (a campaign's)

    @property
    def title(self) -> str:
        return f"Table {self.table}" if self.source == "thesis" else self.table


def load_tables(path: Path | None = None) -> dict[float, ThesisTable]:
    """Tables by subtended angle [deg] from a TOML file laid out as `thesis_tables.toml`
    (the package's own by default)."""
    if path is None:
        with as_file(TABLES_FILE) as packaged:
            return load_tables(packaged)
    tables: dict[float, ThesisTable] = {}
    for entry in load_toml_config(path, _TablesFile).table:
        if entry.subtended_angle_deg in tables:
            raise ConfigError(f"{path}: two tables at {entry.subtended_angle_deg:g}°")
        cells = {
            (frequency, voltage): frozenset(cell.split("/"))
            for frequency, row in entry.rows.items()
            for voltage, cell in zip(entry.voltages_v, row, strict=True)
            if cell
        }
        tables[entry.subtended_angle_deg] = ThesisTable(
            entry.name, entry.subtended_angle_deg, cells
        )
    return tables


THESIS_TABLES = load_tables()


def tables_from_map(
    regimes: Mapping[CellKey, Iterable[str]], name: str, source: str = "measured"
) -> dict[float, ThesisTable]:
    """A measured map (a campaign's regime-map.csv) as reference tables, one per angle, to
    score a simulated map against as the thesis's are. Cells where no run was classified are
    left out, as the thesis left blank the cells it did not fill."""
    tables: dict[float, ThesisTable] = {}
    for (angle, frequency, voltage), found in sorted(regimes.items()):
        labels = frozenset(found)
        if labels:
            table = tables.setdefault(angle, ThesisTable(name, angle, {}, source))
            table.cells[(frequency, voltage)] = labels
    return tables


def jaccard(found: Iterable[str], seen: Iterable[str]) -> float:
    """|A ∩ B| / |A ∪ B|; two empty sets agree fully."""
    a, b = set(found), set(seen)
    union = a | b
    return len(a & b) / len(union) if union else 1.0


@dataclass(frozen=True)
class TableScore:
    table: str
    angle_deg: float
    score: float  # mean Jaccard over the thesis's filled cells that the map has
    cells: dict[tuple[float, float], float]  # per-cell Jaccard
    missing: list[tuple[float, float]]  # thesis cells absent from the map (not scored)


def score_map(
    regimes: Mapping[CellKey, Iterable[str]], tables: Mapping[float, ThesisTable] | None = None
) -> list[TableScore]:
    """Score a map {(angle, f, V): regimes found} against every thesis table it covers."""
    tables = THESIS_TABLES if tables is None else tables
    scores = []
    for angle, table in sorted(tables.items()):
        per_cell: dict[tuple[float, float], float] = {}
        missing = []
        for (frequency, voltage), seen in sorted(table.cells.items()):
            key = (angle, frequency, voltage)
            if key not in regimes:
                missing.append((frequency, voltage))
                continue
            per_cell[(frequency, voltage)] = jaccard(regimes[key], seen)
        if per_cell:
            mean = sum(per_cell.values()) / len(per_cell)
            scores.append(TableScore(table.table, angle, mean, per_cell, missing))
    return scores
