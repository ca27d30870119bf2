"""The channel layout of a rig recording: which topics exist, the JSON schema of each per-sample
channel (what Foxglove plots), and the compact column-block encoding that `read_session` reads.

A stream (encoder, switching, laser, truth) is written twice:
- `/<stream>`: one JSON message per sample (`message_encoding="json"`, a JSON Schema), and
- `/<stream>/block`: N samples per message, encoded as `BLOCK_ENCODING`: the columns one after
  another, each N little-endian values of the dtype the schema lists (column-major, no header).
  N is `len(payload) // row_size`. The schema data (encoding `BLOCK_ENCODING`) is JSON:
  `{"layout": "columns", "columns": [{"name", "dtype", "unit", "description"}, ...]}`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

MCAP_MAGIC = b"\x89MCAP0\r\n"  # an MCAP file starts and ends with it
BLOCK_ENCODING = "rig.columns.v1"
JSON_ENCODING = "json"
EVENTS_TOPIC = "/events"
FORMAT_VERSION = "1"
# Metadata record names written by SessionWriter.
SESSION_METADATA = "session"
RECORDING_METADATA = "rig.recording"
RECORDING_END_METADATA = "rig.recording.end"


# Session metadata key: the mains phase when the output first went on [rad], where known (the
# twins can fix it; nothing on the rig measures it).
MAINS_PHASE_KEY = "mains_phase_at_output_on_rad"


def delay_key(stream: str) -> str:
    """Session metadata key of a stream's known sample-to-last-byte delay [s] (taken out of
    the recorded times; an offline refit from the receive times takes it out again)."""
    return f"{stream}_delay_s"


class RecordingFormatError(ValueError):
    """A file that is MCAP but not laid out as a rig recording (or a damaged block)."""


@dataclass(frozen=True)
class Column:
    name: str
    dtype: str  # numpy dtype string, always little-endian
    unit: str
    description: str
    in_json: bool = True  # also a field of the per-sample JSON message
    nullable: bool = False  # JSON writes non-finite values as null

    @property
    def numpy_dtype(self) -> np.dtype:
        return np.dtype(self.dtype)


@dataclass(frozen=True)
class StreamLayout:
    """One stream: its topics, columns, and how a sample becomes JSON and a block row."""

    name: str
    schema_name: str
    description: str
    columns: tuple[Column, ...]

    @property
    def topic(self) -> str:
        return f"/{self.name}"

    @property
    def block_topic(self) -> str:
        return f"/{self.name}/block"

    @property
    def block_schema_name(self) -> str:
        return f"{self.schema_name}Block"

    @property
    def column_names(self) -> tuple[str, ...]:
        return tuple(column.name for column in self.columns)

    @property
    def json_columns(self) -> tuple[Column, ...]:
        return tuple(column for column in self.columns if column.in_json)

    @property
    def row_size(self) -> int:
        return sum(column.numpy_dtype.itemsize for column in self.columns)

    def json_schema(self) -> bytes:
        properties: dict[str, object] = {}
        for column in self.json_columns:
            kind = "integer" if column.numpy_dtype.kind in "iu" else "number"
            properties[column.name] = {
                "type": [kind, "null"] if column.nullable else kind,
                "description": f"{column.description} [{column.unit}]",
            }
        schema = {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.description,
            "type": "object",
            "properties": properties,
            "required": [column.name for column in self.json_columns],
        }
        return json.dumps(schema, indent=1).encode()

    def block_schema(self) -> bytes:
        description = {
            "layout": "columns",
            "description": (
                f"{self.description}. Payload: the columns in this order, each N little-endian "
                "values of its dtype, N = payload length / row_size."
            ),
            "row_size": self.row_size,
            "columns": [
                {"name": c.name, "dtype": c.dtype, "unit": c.unit, "description": c.description}
                for c in self.columns
            ],
        }
        return json.dumps(description, indent=1).encode()

    @classmethod
    def from_block_schema(cls, name: str, schema_name: str, data: bytes) -> StreamLayout:
        """Rebuild a layout from a file's block schema, so reading follows the file."""
        try:
            description = json.loads(data)
            columns = tuple(
                Column(c["name"], c["dtype"], c.get("unit", ""), c.get("description", ""))
                for c in description["columns"]
            )
            for column in columns:
                if column.numpy_dtype.byteorder == ">":
                    raise RecordingFormatError(f"{name}: column {column.name} is big-endian")
        except (KeyError, TypeError, ValueError) as error:
            raise RecordingFormatError(f"{name}: unreadable block schema ({error})") from None
        return cls(
            name, schema_name.removesuffix("Block"), description.get("description", ""), columns
        )

    def check_columns(self, columns: Mapping[str, np.ndarray]) -> int:
        """Check that `columns` holds every column with one common length; return it."""
        missing = set(self.column_names) - set(columns)
        if missing:
            raise ValueError(f"{self.name}: missing columns {sorted(missing)}")
        lengths = {name: len(columns[name]) for name in self.column_names}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"{self.name}: columns differ in length {lengths}")
        return next(iter(lengths.values()))

    def encode_block(self, columns: Mapping[str, np.ndarray], start: int, stop: int) -> bytes:
        return b"".join(
            np.ascontiguousarray(columns[c.name][start:stop], dtype=c.numpy_dtype).tobytes()
            for c in self.columns
        )

    def decode_blocks(
        self, payloads: Sequence[bytes | memoryview], skip: frozenset[str] = frozenset()
    ) -> dict[str, np.ndarray]:
        """Concatenate the rows of many block payloads into one array per column (but those
        in `skip`)."""
        row_size = self.row_size
        wanted = [c for c in self.columns if c.name not in skip]
        total = 0
        for index, payload in enumerate(payloads):
            rows, remainder = divmod(len(payload), row_size)
            if remainder:
                raise RecordingFormatError(
                    f"{self.block_topic}: block {index} has {len(payload)} bytes, not a multiple "
                    f"of the {row_size}-byte row"
                )
            total += rows
        output = {c.name: np.empty(total, c.numpy_dtype.newbyteorder("=")) for c in wanted}
        starts = {}
        offset = 0
        for column in self.columns:
            starts[column.name] = offset  # in units of rows × itemsize, per payload
            offset += column.numpy_dtype.itemsize
        filled = 0
        for payload in payloads:
            rows = len(payload) // row_size
            for column in wanted:
                dtype = column.numpy_dtype
                output[column.name][filled : filled + rows] = np.frombuffer(
                    payload, dtype, rows, starts[column.name] * rows
                )
            filled += rows
        return output

    def json_payloads(self, columns: Mapping[str, np.ndarray]) -> list[bytes]:
        """One compact JSON object per sample. Non-finite floats become null (JSON has no NaN)."""
        fields = self.json_columns
        values: list[list[object]] = []
        formats: list[str] = []
        for column in fields:
            array = np.asarray(columns[column.name])
            if column.numpy_dtype.kind in "iu":
                formats.append("%d")
                values.append(array.astype(np.int64).tolist())
            elif np.isfinite(array).all():
                formats.append(_FLOAT_FORMAT)
                values.append(array.astype(np.float64).tolist())
            else:
                formats.append("%s")
                values.append(
                    [
                        _FLOAT_FORMAT % v if math.isfinite(v) else "null"
                        for v in array.astype(np.float64).tolist()
                    ]
                )
        template = "{" + ",".join(f'"{c.name}":{f}' for c, f in zip(fields, formats, strict=True))
        template += "}"
        return [(template % row).encode() for row in zip(*values, strict=True)]


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# Enough digits for µs over days of device time and for nm of displacement.
_FLOAT_FORMAT = "%.12g"

SYNC_TIME = Column(
    "sync_time_ns", "<i8", "ns", "synchronized host-epoch time (= log_time)", in_json=False
)
RECEIVE_TIME = Column(
    "receive_time_ns",
    "<i8",
    "ns",
    "host time the sample's bytes arrived (transport back-dated); equal to sync_time_ns when "
    "the recorder was not given it",
    in_json=False,
)
DEVICE_TIME = Column("device_time_s", "<f8", "s", "the device's own clock, unwrapped")

ENCODER = StreamLayout(
    name="encoder",
    schema_name="rig.Encoder",
    description="AEAT encoder samples read by the Arduino",
    columns=(
        SYNC_TIME,
        DEVICE_TIME,
        Column("counts", "<i4", "counts", "raw encoder counts, 0 .. counts_per_rev-1"),
        Column("angle_rad", "<f8", "rad", "counts as an angle in one revolution", nullable=True),
        Column(
            "angle_unwrapped_rad",
            "<f8",
            "rad",
            "angle continuous across revolutions",
            nullable=True,
        ),
        RECEIVE_TIME,
    ),
)

SWITCHING = StreamLayout(
    name="switching",
    schema_name="rig.Switching",
    description="The relay switching signal as sampled with the encoder (0 off, 1 on)",
    columns=(SYNC_TIME, Column("level", "<u1", "", "relay signal, 0 off / 1 on")),
)

LASER = StreamLayout(
    name="laser",
    schema_name="rig.Laser",
    description="ILD1700 laser samples: support displacement",
    columns=(
        SYNC_TIME,
        Column(
            "device_time_s", "<f8", "s", "reconstructed sensor time: sample index / nominal rate"
        ),
        Column("digits", "<i4", "digits", "raw 14-bit value as sent"),
        Column(
            "displacement_mm",
            "<f8",
            "mm",
            "support displacement, up positive; null if flagged",
            nullable=True,
        ),
        Column("flags", "<i4", "", "0 good, else the sensor's error code"),
        RECEIVE_TIME,
    ),
)

RECORDED_STREAMS: tuple[StreamLayout, ...] = (ENCODER, SWITCHING, LASER)


def truth_layout(names: Sequence[str]) -> StreamLayout:
    """The model's true states of a simulated session, one float column per state."""
    for name in names:
        if not _IDENTIFIER.fullmatch(name) or name == SYNC_TIME.name:
            raise ValueError(
                f"truth state name {name!r} must be an identifier other than {SYNC_TIME.name}"
            )
    return StreamLayout(
        name="truth",
        schema_name="rig.Truth",
        description="Simulated model states (only in simulated sessions)",
        columns=(
            SYNC_TIME,
            *(Column(n, "<f8", "SI", f"model state {n}", nullable=True) for n in names),
        ),
    )


EVENT_SCHEMA_NAME = "rig.Event"
EVENT_SCHEMA = json.dumps(
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": EVENT_SCHEMA_NAME,
        "description": "Session events: waveform uploaded, output on/off, faults, user marks",
        "type": "object",
        "properties": {
            "kind": {
                "type": "string",
                "description": "waveform_uploaded, output_on, fault, mark, ...",
            },
            "detail": {"type": "object", "description": "kind-specific fields"},
        },
        "required": ["kind", "detail"],
    },
    indent=1,
).encode()
