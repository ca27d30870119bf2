"""Exporting a recording for other tools: CSV (one file per stream, in a directory) or one NPZ
archive of arrays. Times are seconds from the session start, as in SessionData."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np

from rig.recording.layout import SESSION_METADATA
from rig.recording.reader import RawRecording, load_recording

ExportFormat = Literal["csv", "npz"]


def export_session(path: str | Path, out: str | Path, fmt: ExportFormat = "csv") -> list[Path]:
    """Export `path` to `out`: for csv a directory (created) with `<stream>.csv`, `events.csv`
    and `metadata.json`; for npz one archive with `<stream>_<column>` arrays plus
    `metadata_json` and `events_json`. Returns the files written."""
    raw = load_recording(path, attachments=True)
    out = Path(out)
    if fmt == "csv":
        return _export_csv(raw, out)
    if fmt == "npz":
        return [_export_npz(raw, out)]
    raise ValueError(f"format must be 'csv' or 'npz' (got {fmt!r})")


def _time_columns(raw: RawRecording, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Columns with a `time_s` column first (seconds from the session start)."""
    return {"time_s": (columns["sync_time_ns"] - raw.start_time_ns) * 1e-9, **columns}


def _export_csv(raw: RawRecording, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, columns in raw.streams.items():
        table = _time_columns(raw, columns)
        formats = [_csv_format(values) for values in table.values()]
        target = out / f"{name}.csv"
        with open(target, "w", encoding="utf-8", newline="\n") as file:
            file.write(",".join(table) + "\n")
            rows = zip(*(values.tolist() for values in table.values()), strict=True)
            template = ",".join(formats) + "\n"
            file.writelines(template % row for row in rows)
        written.append(target)
    events = out / "events.csv"
    with open(events, "w", encoding="utf-8", newline="\n") as file:
        file.write("time_s,kind,detail_json\n")
        for time_ns, kind, detail in raw.events:
            detail_text = json.dumps(detail, separators=(",", ":")).replace('"', '""')
            file.write(f'{(time_ns - raw.start_time_ns) * 1e-9:.9f},{kind},"{detail_text}"\n')
    written.append(events)
    metadata = out / "metadata.json"
    metadata.write_text(json.dumps(_metadata_document(raw), indent=2), encoding="utf-8")
    written.append(metadata)
    return written


def _export_npz(raw: RawRecording, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for name, columns in raw.streams.items():
        for column, values in _time_columns(raw, columns).items():
            arrays[f"{name}_{column}"] = values
    arrays["events_json"] = np.array(
        json.dumps(
            [
                {"time_s": (t - raw.start_time_ns) * 1e-9, "kind": kind, "detail": detail}
                for t, kind, detail in raw.events
            ]
        )
    )
    arrays["metadata_json"] = np.array(json.dumps(_metadata_document(raw)))
    partial = out.with_name(out.name + ".partial")  # an earlier archive stays if this fails
    with open(partial, "wb") as file:  # a path would get ".npz" added: write the name given
        np.savez_compressed(file, **arrays)
    partial.replace(out)
    return out


def _metadata_document(raw: RawRecording) -> dict[str, object]:
    return {
        "start_time_ns": raw.start_time_ns,
        "session": raw.metadata.get(SESSION_METADATA, {}),
        "records": raw.metadata,
        "attachments": raw.attachments,
    }


def _csv_format(values: np.ndarray) -> str:
    if values.dtype.kind in "iu":
        return "%d"
    return "%.17g"  # round-trips float64 exactly
