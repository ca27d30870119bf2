"""The small interfaces the session runner composes (in the spirit of ophyd devices). A driver
knows its transport and bytes; the runner knows only these Protocols. Twins satisfy the same
interfaces because the same driver classes talk to them over real transports.

Time tags follow the NIDAS recipe (docs/instruments.md §6): every sample carries the host
`time.monotonic_ns()` taken right after the read that delivered its last byte, and that byte's
index within the read, so its arrival was about `host_time_ns − (read_length − byte_offset) ·
t_byte`. A sample can be handed out in a later batch than the read that delivered it (a
decoder that waits for the next line or value to vouch for it); its tags still name that read.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

# progress(points_sent, points_total), called after each chunk of an upload.
UploadProgress = Callable[[int, int], None]


class InstrumentError(RuntimeError):
    """An instrument did something the driver cannot turn into good data (said plainly)."""


class InstrumentTimeout(InstrumentError):
    """An instrument stopped answering or streaming within its timeout."""


@dataclass
class AngleBatch:
    """Encoder samples decoded from one read. Arrays share one length."""

    host_time_ns: np.ndarray  # int64, host time.monotonic_ns() right after the delivering read
    byte_offset: np.ndarray  # int64, index of the sample's last byte within that read
    device_time_s: np.ndarray  # float64, the board's clock, unwrapped
    counts: np.ndarray  # int64 raw counts as sent
    angle_rad: np.ndarray  # float64, counts → radians from the configured zero, unwrapped
    switching: np.ndarray  # uint8 relay signal 0/1 (thresholded A3 or a bit)
    sequence: np.ndarray  # int64 sample sequence (line number in the stream for the legacy sketch)
    counts_per_rev: int
    dropped: int  # samples known lost since the previous batch (sequence gaps, bad lines)
    # int64, bytes between the previous sample and this one that were no sample of the board's
    # (garbage, broken frames beyond the lost samples' own length); 0 on a clean line
    junk_bytes: np.ndarray


@dataclass
class DisplacementBatch:
    """Laser values decoded from one read. Arrays share one length. Flagged values stay in the
    batch (flags != 0, displacement NaN) so the value sequence keeps its timing."""

    host_time_ns: np.ndarray  # int64, host time.monotonic_ns() right after the delivering read
    byte_offset: np.ndarray  # int64, index of the value's last byte within that read
    digits: np.ndarray  # int64 raw values
    displacement_mm: np.ndarray  # float64 from the start of the measuring range, NaN if flagged
    flags: np.ndarray  # int64, 0 good, else an error code 16369..16383 or a FLAG_* of ild1700
    # int64, the value's place in the sensor's output as far as the bytes tell: a stretch of
    # bytes that are no value takes no place, so the next value is marked `resync`
    sample_index: np.ndarray
    sample_period_s: float  # nominal output period, so device time ≈ sample_index · period
    dropped: int  # values known lost since the previous batch
    # bool, the bytes cannot tell how many values were lost just before this one (it follows
    # bytes that were no value, or the port was reopened): the receive times must (rig.sync)
    resync: np.ndarray
    junk_bytes: np.ndarray  # int64, bytes before this value (since the previous) that were none


@dataclass(frozen=True)
class UploadReport:
    """What an upload did, and whether the instrument confirmed it."""

    points: int
    chunks: int
    bytes_sent: int
    verified: bool | None  # None: the instrument offers no way to check (said in `note`)
    note: str


@runtime_checkable
class AngleSource(Protocol):
    def open(self) -> None: ...
    def close(self) -> None: ...
    def identify(self) -> str:
        """Which protocol/firmware the board speaks, e.g. 'legacy-a7' or 'rigenc-v1'."""
        ...

    def read(self, timeout_s: float) -> AngleBatch:
        """Return whatever samples arrived within timeout_s (possibly none)."""
        ...


@runtime_checkable
class DisplacementSource(Protocol):
    def open(self) -> None: ...
    def close(self) -> None: ...
    def identify(self) -> str: ...
    def start(self) -> None:
        """Configure and start the value stream."""
        ...

    def stop(self) -> None: ...
    def read(self, timeout_s: float) -> DisplacementBatch: ...


@runtime_checkable
class WaveformGenerator(Protocol):
    def open(self) -> None: ...
    def close(self) -> None: ...
    def identify(self) -> str: ...
    def reset(self) -> None: ...
    def upload(self, levels: np.ndarray, progress: UploadProgress | None = None) -> UploadReport:
        """Write the switching points (0/1) into waveform memory, in chunks."""
        ...

    def set_point_rate(self, hz: float) -> None: ...
    def execute(self) -> None:
        """Apply staged changes (Wavetek `I`)."""
        ...

    def output(self, on: bool) -> None: ...
    def capabilities(self) -> dict[str, object]:
        """What it can do: memory size, point-rate range, confirmed commands."""
        ...


@runtime_checkable
class SupplyVoltage(Protocol):
    """The solenoid's supply amplitude, where something other than a hand sets it: a
    programmable supply (none chosen yet; its twin is `sim_devices.supply.SupplyTwin`)."""

    def open(self) -> None: ...
    def close(self) -> None: ...
    def identify(self) -> str: ...
    def set_voltage(self, volts: float) -> float:
        """Set the amplitude [V]; returns what the supply reports it is now."""
        ...

    def voltage(self) -> float:
        """The amplitude the supply reports [V]."""
        ...
