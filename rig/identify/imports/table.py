"""Importing a plain CSV record: a time column (or a fixed sample rate) and an angle or a
displacement column (a free decay from another rig, an export of some other logger).

Real loggers write what their firmware counts: microseconds of a board's clock, encoder
counts, a few lines of settings before the data, a word such as `Done` after it. The units
are named by the user (`--time-unit`, `--angle-unit counts:N`); lines before the data are
skipped (`skip_rows`), columns may be named by their header or by their number, and the
lines after the last number that are not numbers are left out and said so. Records whose
times jump (a logger that writes packets with pauses between them) keep their gaps: the
identification splits the record there (`measured.segments_of`) and fits each segment with
its own initial states; the import reports the segments it sees."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.identify.measured import lattice_step, segments_of
from rig.session_data import AngleStream, DisplacementStream, SessionData

ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180}
DISPLACEMENT_UNITS = {"m": 1.0, "mm": 1e-3}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
CSV_COUNTS_PER_REV = 1 << 20  # counts are not in a CSV; a fine grid keeps the format valid


@dataclass
class CsvImport:
    """The session, and what the import noticed (printed by the command, kept in the
    session's metadata as `import_*` keys)."""

    data: SessionData
    notes: dict[str, object] = field(default_factory=dict)


def angle_scale(unit: str) -> tuple[float, float]:
    """(radians per unit, resolution [rad] or 0 when it must be read off the data) of an
    angle unit: `rad`, `deg` or `counts:N` (N counts per revolution)."""
    if unit in ANGLE_UNITS:
        return ANGLE_UNITS[unit], 0.0
    kind, _, number = unit.partition(":")
    if kind == "counts":
        try:
            per_rev = float(number)
        except ValueError:
            per_rev = 0.0
        if per_rev > 0 and math.isfinite(per_rev):
            return 2 * math.pi / per_rev, 2 * math.pi / per_rev
    raise ValueError(f"--angle-unit must be rad, deg or counts:N (N counts per revolution, "
                     f"e.g. counts:4000), got {unit!r}")


def _rows(path: Path, skip_rows: int) -> tuple[list[list[str]], int]:
    """The file's rows after `skip_rows` lines, split on its sniffed delimiter, and the line
    number of the first."""
    with path.open(newline="", encoding="utf-8-sig") as handle:
        lines = handle.read().splitlines()
    body = lines[skip_rows:]
    sample = "\n".join(body[:50])
    try:
        dialect: type[csv.Dialect] | csv.Dialect = csv.Sniffer().sniff(
            sample, delimiters=",;\t ")
    except csv.Error:  # one column: nothing to split on
        dialect = csv.excel
    rows = [[cell.strip() for cell in row] for row in csv.reader(io.StringIO("\n".join(body)),
                                                                  dialect)]
    return rows, skip_rows + 1


def _number(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def _columns(path: Path, names: list[str], skip_rows: int, header: bool
             ) -> tuple[dict[str, np.ndarray], list[str]]:
    """The named columns as numbers (a name is a header entry, or a column's number from 1),
    and the non-numeric lines left out after the data."""
    rows, first_line = _rows(path, skip_rows)
    titles = rows[0] if header and rows else []
    data, line = (rows[1:], first_line + 1) if header else (rows, first_line)
    index = {}
    for name in names:
        if name in titles:
            index[name] = titles.index(name)
        elif name.isdigit() and int(name) >= 1:
            index[name] = int(name) - 1
        else:
            raise ValueError(f"{path}: no column named {name!r}; the header has {titles}"
                             if header else f"{path}: with no header, name columns by "
                             f"number from 1 (got {name!r})")
    while data and not any(data[-1]):
        data.pop()
    trailer: list[str] = []
    # Loggers end with a word (`Done`): lines after the last number that hold none are left
    # out; a non-number among the data is still an error.
    while data and all(_number(c) is None for c in data[-1] if c):
        trailer.insert(0, ",".join(data.pop()))
    values: dict[str, list[float]] = {n: [] for n in names}
    for number, row in enumerate(data, start=line):
        if not any(row):
            continue
        for name, k in index.items():
            value = _number(row[k]) if k < len(row) else None
            if value is None:
                raise ValueError(f"{path}:{number}: column {name!r} is not a number "
                                 f"({row[k] if k < len(row) else 'missing'!r})")
            values[name].append(value)
    return {n: np.array(v) for n, v in values.items()}, trailer


def import_csv(path: str | Path, time_column: str | None, angle_column: str | None = None,
               angle_unit: str = "rad", displacement_column: str | None = None,
               displacement_unit: str = "m", time_unit: str = "s",
               sample_rate_hz: float | None = None, skip_rows: int = 0,
               header: bool = True) -> CsvImport:
    """A session from a CSV file: times from `time_column` (in `time_unit`) or, with
    `sample_rate_hz`, sample k at k / rate; `skip_rows` lines before the header row (or
    before the data, without `header`)."""
    path = Path(path)
    if (angle_column is None) == (displacement_column is None):
        raise ValueError("give exactly one of an angle column and a displacement column")
    if (time_column is None) == (sample_rate_hz is None):
        raise ValueError("give exactly one of a time column (--time-col) and a fixed sample "
                         "rate (--sample-rate)")
    if sample_rate_hz is not None and not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise ValueError(f"--sample-rate must be a positive rate [Hz], got {sample_rate_hz}")
    if skip_rows < 0:
        raise ValueError(f"--skip-rows must be 0 or more, got {skip_rows}")
    per_unit, resolution = angle_scale(angle_unit) if angle_column is not None else (1.0, 0.0)
    if displacement_unit not in DISPLACEMENT_UNITS:
        raise ValueError(f"--displacement-unit must be one of {tuple(DISPLACEMENT_UNITS)}, "
                         f"got {displacement_unit!r}")
    if time_unit not in TIME_UNITS:
        raise ValueError(f"--time-unit must be one of {tuple(TIME_UNITS)}, got {time_unit!r}")
    value_column = angle_column or displacement_column
    assert value_column is not None
    names = [value_column] if time_column is None else [time_column, value_column]
    columns, trailer = _columns(path, names, skip_rows, header)
    raw = columns[value_column]
    if time_column is None:
        assert sample_rate_hz is not None
        time = np.arange(len(raw)) / sample_rate_hz
    else:
        time = columns[time_column] * TIME_UNITS[time_unit]
    order = np.argsort(time, kind="stable")
    time = time[order] - time[order][0]
    if len(time) < 10 or np.any(np.diff(time) <= 0):
        raise ValueError(f"{path}: the time column must hold at least 10 distinct times")
    data = SessionData(metadata={"source": "csv", "csv_file": path.name})
    notes: dict[str, object] = {}
    if trailer:
        notes["trailer_left_out"] = trailer
    segments = segments_of(time)
    if len(segments) > 1:
        notes["segments"] = [[round(float(a), 6), round(float(b), 6)] for a, b in segments]
    if angle_column is not None:
        angle = raw[order] * per_unit
        wrapped = np.mod(angle, 2 * math.pi)
        counts = np.floor(wrapped / (2 * math.pi) * CSV_COUNTS_PER_REV).astype(np.int64)
        data.angle = AngleStream(time, time.copy(), counts % CSV_COUNTS_PER_REV, angle,
                                 CSV_COUNTS_PER_REV)
        data.metadata["angle_resolution_rad"] = repr(resolution or lattice_step(angle))
    else:
        metres = raw[order] * DISPLACEMENT_UNITS[displacement_unit]
        data.displacement = DisplacementStream(time, time.copy(),
                                               np.zeros(len(time), dtype=np.int64), metres,
                                               np.zeros(len(time), dtype=np.int64))
        data.metadata["displacement_resolution_m"] = repr(lattice_step(metres))
    data.metadata.update({f"import_{k}": json.dumps(v) for k, v in notes.items()})
    return CsvImport(data, notes)
