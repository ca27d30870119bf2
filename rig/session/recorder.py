"""The writer side of a session: one thread owns the `SessionWriter` and takes the instruments'
batches from a queue, puts every sample on the session clock (rig.sync) and writes it.

The session clock is the host clock (`time.monotonic_ns` read by the drivers, shifted onto the
unix epoch at the start). With twins running faster than real time it runs `speed` times as
fast as the host clock, so that device clocks keep their real rate on it and a recording of
60 s of plant time is 60 s long, however fast it was made."""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import numpy as np

from drivers.interfaces import AngleBatch, DisplacementBatch
from rig.recording import SessionWriter
from rig.session.monitor import SessionMonitor
from rig.sync import (
    OnlineClockSync,
    Settled,
    SlotResync,
    byte_time_s,
    grouped_arrival_times_ns,
)

# Largest backlog of batches before the readers are told the writer cannot keep up.
QUEUE_LIMIT = 10_000
MERGE_LIMIT = 500  # queue items taken at once by the writer thread
PUT_WAIT_S = 1.0  # a full queue for this long: the host cannot keep up, the session stops
# At the end the backlog is written whole however long it takes, unless the writer thread
# makes no progress at all for this long (a hung disk).
FINISH_STALL_S = 10.0

BatchT = TypeVar("BatchT", AngleBatch, DisplacementBatch)


def _rows(batch: BatchT, first: int, stop: int) -> BatchT:
    """Samples [first, stop) of a batch (its losses go with the first part)."""
    part: dict[str, Any] = {}
    for item in fields(batch):
        value = getattr(batch, item.name)
        if isinstance(value, np.ndarray):
            part[item.name] = value[first:stop]
        elif item.name == "dropped":
            part[item.name] = value if first == 0 else 0
        else:
            part[item.name] = value
    return type(batch)(**part)


def _arrival_ns(
    host_time_ns: np.ndarray, byte_offset: np.ndarray, junk_bytes: np.ndarray, byte_s: float
) -> np.ndarray:
    """Back-dated arrival of each sample, counting the instrument's own bytes only: noise is
    no byte of the instrument's and did not hold its bytes back (a device's UART keeps its
    pace), so the samples before it in a read arrived no earlier for it."""
    own_offset = byte_offset - np.cumsum(junk_bytes)
    return grouped_arrival_times_ns(host_time_ns, own_offset, 1, byte_s)


def _merge(first: BatchT, second: BatchT) -> BatchT:
    """Two consecutive batches of one stream as one: arrays joined, losses added."""
    merged: dict[str, Any] = {}
    for item in fields(first):
        a, b = getattr(first, item.name), getattr(second, item.name)
        if isinstance(a, np.ndarray):
            merged[item.name] = np.concatenate([a, b])
        elif item.name == "dropped":
            merged[item.name] = a + b
        else:
            merged[item.name] = b  # per-stream constants (counts per revolution, period)
    return type(first)(**merged)


class SessionClock:
    """Host `time.monotonic_ns()` to session ns on the unix epoch, `speed` times as fast."""

    def __init__(self, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0 (got {speed})")
        self.speed = speed
        self.start_monotonic_ns = time.monotonic_ns()
        self.start_ns = time.time_ns()

    def from_monotonic(self, monotonic_ns: np.ndarray) -> np.ndarray:
        elapsed = np.asarray(monotonic_ns, dtype=np.int64) - self.start_monotonic_ns
        if self.speed == 1.0:
            return self.start_ns + elapsed
        return self.start_ns + np.round(elapsed * self.speed).astype(np.int64)

    def now_ns(self) -> int:
        return int(self.from_monotonic(np.array([time.monotonic_ns()]))[0])

    def now_s(self) -> float:
        """Session seconds since the start."""
        return (self.now_ns() - self.start_ns) * 1e-9


@dataclass(frozen=True)
class LaserMount:
    """Sensor reading → support displacement: y = direction · (reading − zero) [mm]."""

    zero_mm: float | None  # None: the median reading before the output first goes on (at rest)
    direction: int


@dataclass
class _Truth:
    session_ns: np.ndarray
    states: dict[str, np.ndarray]


@dataclass
class _Event:
    time_ns: int
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass
class _End:
    detail: dict[str, Any]


class Recorder:
    """Owns the SessionWriter on its own thread; `put_*` may be called from any thread."""

    def __init__(
        self,
        writer: SessionWriter,
        clock: SessionClock,
        monitor: SessionMonitor,
        encoder_baud: float,
        laser_baud: float,
        encoder_delay_s: float,
        laser_delay_s: float,
        laser_mount: LaserMount,
        stall_timeout_s: float,
        on_fault: Callable[[str], None],
        laser_value_bytes: int = 2,
    ) -> None:
        """`laser_value_bytes`: one laser value on the wire (2 binary, 6 ASCII)."""
        self.writer = writer
        self.clock = clock
        self.monitor = monitor
        self.on_fault = on_fault
        self._queue: queue.Queue[object] = queue.Queue(QUEUE_LIMIT)
        # Bytes are back-dated on the host clock, before it becomes the session clock; twins
        # faster than real time send their bytes `speed` times as fast as the baud allows.
        self._encoder_byte_s = byte_time_s(encoder_baud) / clock.speed
        self._laser_byte_s = byte_time_s(laser_baud) / clock.speed
        # A reader stalled longer than this is reported lost; shorter stalls are no clock break.
        # Strictly increasing times keep each stream's order in the recording. The delays from
        # a sample to its last byte (rig.session.delays) are device time, so session time.
        break_s = stall_timeout_s * clock.speed
        self._encoder_sync = OnlineClockSync(
            break_s=break_s, min_step_ns=1, transport_delay_s=encoder_delay_s
        )
        self._laser_sync = OnlineClockSync(
            break_s=break_s, min_step_ns=1, transport_delay_s=laser_delay_s
        )
        self._laser_value_bytes = laser_value_bytes
        self._laser_slots: SlotResync | None = None  # made with the first value's period
        # Laser values waiting for their slots (after a corruption burst or a reconnection).
        self._unplaced: tuple[DisplacementBatch, np.ndarray] | None = None
        self._encoder_sequence: int | None = None
        self._mount = laser_mount
        self._laser_zero_mm = laser_mount.zero_mm
        self._held_laser: list[DisplacementBatch] = []
        self.samples = {"encoder": 0, "laser": 0}
        self.dropped = {"encoder": 0, "laser": 0}
        # Corruption bursts on each line and the bytes in them that were none of the
        # instrument's (counted apart from the samples lost: `dropped`).
        self.bursts = {"encoder": 0, "laser": 0}
        self.inserted_bytes = {"encoder": 0, "laser": 0}
        self.lost_bytes = {"encoder": 0, "laser": 0}
        self.failed = False
        self._handled = 0  # items taken off the queue: the writer's progress
        self._behind = False  # the queue was found full (said once)
        self._thread = threading.Thread(target=self._run, name="session-writer", daemon=True)

    def start(self) -> Recorder:
        self._thread.start()
        return self

    # -- producers (any thread) --------------------------------------------------------------

    def _put(self, item: object) -> None:
        try:
            self._queue.put(item, timeout=PUT_WAIT_S)
            return
        except queue.Full:
            if not self._behind:
                self._behind = True
                self.on_fault(
                    f"the recording cannot keep up: {QUEUE_LIMIT} batches waited to be "
                    f"written for {PUT_WAIT_S:g} s (the host is too busy); stopping with all "
                    "data so far"
                )
        # Kept all the same: the session is stopping, and the writer drains the queue.
        while self._thread.is_alive():
            with contextlib.suppress(queue.Full):
                self._queue.put(item, timeout=0.5)
                return

    def put_encoder(self, batch: AngleBatch) -> None:
        self._put(batch)

    def put_laser(self, batch: DisplacementBatch) -> None:
        self._put(batch)

    def put_truth(self, session_ns: np.ndarray, states: dict[str, np.ndarray]) -> None:
        """The simulated plant's true states (twin sessions only)."""
        self._put(_Truth(session_ns, states))

    def put_event(
        self, kind: str, detail: dict[str, Any] | None = None, time_ns: int | None = None
    ) -> int:
        """Queue an event at `time_ns` (default: now on the session clock); returns it."""
        at = self.clock.now_ns() if time_ns is None else time_ns
        self._put(_Event(at, kind, dict(detail or {})))
        return at

    def finish(self, end_detail: dict[str, Any], stall_s: float = FINISH_STALL_S) -> bool:
        """Write what is queued, then a `session_end` event with `end_detail` and the final
        figures of every sample written, and stop the thread. Waits as long as the thread
        makes progress; True once it has ended, and only then may the caller close the
        writer (closing it under the thread would lose the backlog)."""
        self._put(_End(end_detail))
        handled, since = self._handled, time.monotonic()
        while self._thread.is_alive():
            self._thread.join(0.1)
            if self._handled != handled:
                handled, since = self._handled, time.monotonic()
            elif time.monotonic() - since > stall_s:
                return False
        return True

    @property
    def finished(self) -> bool:
        """The writer thread has ended: the writer may be closed."""
        return not self._thread.is_alive()

    @property
    def laser_zero_mm(self) -> float | None:
        return self._laser_zero_mm

    # -- the writer thread ---------------------------------------------------------------------

    def _next_items(self) -> list[object]:
        """The next item and everything queued behind it, each stream's batches between two
        other items (events, truth) merged into one: per-write costs (clock fit, live
        figures, the writer's bookkeeping) then do not grow with the number of reads, however
        the readers' batches interleave. Streams are independent; events keep their place."""
        taken = [self._queue.get()]
        while len(taken) < MERGE_LIMIT:
            try:
                taken.append(self._queue.get_nowait())
            except queue.Empty:
                break
        items: list[object] = []
        merged: dict[type, Any] = {}
        for item in taken:
            if isinstance(item, AngleBatch | DisplacementBatch):
                kind = type(item)
                merged[kind] = _merge(merged[kind], item) if kind in merged else item
            else:
                items.extend(merged.values())
                merged.clear()
                items.append(item)
        items.extend(merged.values())
        return items

    def _run(self) -> None:
        while True:
            for item in self._next_items():
                if isinstance(item, _End):
                    self._end(item.detail)
                    return
                if not self.failed:  # after a failure: drain, so producers never block
                    self._write(item)
                self._handled += 1

    def _write(self, item: object) -> None:
        try:
            if isinstance(item, AngleBatch):
                self._write_encoder(item)
            elif isinstance(item, DisplacementBatch):
                self._write_laser(item)
            elif isinstance(item, _Truth):
                self.writer.write_truth(item.session_ns, item.states)
            elif isinstance(item, _Event):
                if item.kind == "output_on":
                    self._release_held_laser()
                self.writer.write_event(item.time_ns, item.kind, item.detail)
        except Exception as error:  # disk full, a bad sample array, ...: stop the session
            self.failed = True
            self.on_fault(f"recording failed: {error}")

    def _end(self, detail: dict[str, Any]) -> None:
        self._release_held_laser()
        if self._laser_slots is not None and not self.failed:
            try:  # the laser values still waiting for their slots
                self._write_placed(self._laser_slots.flush())
            except Exception as error:  # as in _write: say so, keep what is there
                self.failed = True
                self.on_fault(f"recording failed: {error}")
        figures = self.monitor.snapshot()
        detail = {
            **detail,
            "encoder_samples": self.samples["encoder"],
            "laser_samples": self.samples["laser"],
            "encoder_dropped": self.dropped["encoder"],
            "laser_dropped": self.dropped["laser"],
            "encoder_corruption_bursts": self.bursts["encoder"],
            "laser_corruption_bursts": self.bursts["laser"],
            "encoder_inserted_bytes": self.inserted_bytes["encoder"],
            "laser_inserted_bytes": self.inserted_bytes["laser"],
            "encoder_lost_bytes": self.lost_bytes["encoder"],
            "laser_lost_bytes": self.lost_bytes["laser"],
            "rotations": figures.rotations,
            "net_rotations": figures.net_rotations,
        }
        if not self.failed:
            try:
                self.writer.write_event(self.clock.now_ns(), "session_end", detail)
            except Exception as error:  # the file is failing: say so, keep what is there
                self.on_fault(f"recording failed: {error}")

    def _session_s(self, sync_ns: np.ndarray) -> np.ndarray:
        return (sync_ns - self.clock.start_ns) * 1e-9

    def _write_encoder(self, batch: AngleBatch) -> None:
        self.dropped["encoder"] += batch.dropped
        if len(batch.counts) == 0:
            self.monitor.add_angle(np.empty(0), np.empty(0), np.empty(0), batch.dropped)
            return
        arrival = _arrival_ns(
            batch.host_time_ns, batch.byte_offset, batch.junk_bytes, self._encoder_byte_s
        )
        receive = self.clock.from_monotonic(arrival)
        sync = self._encoder_sync.update(batch.device_time_s, receive)
        previous = self._encoder_sequence
        before = batch.sequence[0] - 1 if previous is None else previous
        lost = np.maximum(np.diff(np.concatenate([[before], batch.sequence])) - 1, 0)
        self._encoder_sequence = int(batch.sequence[-1])
        for row in np.flatnonzero(batch.junk_bytes > 0).tolist():
            junk = int(batch.junk_bytes[row])
            self._burst("encoder", int(sync[row]), junk, int(lost[row]), own=0)
        unwrapped = np.asarray(batch.angle_rad, dtype=np.float64)
        wrapped = np.mod(unwrapped + math.pi, 2 * math.pi) - math.pi
        self.writer.write_encoder(
            sync, batch.device_time_s, batch.counts, wrapped, unwrapped, receive_time_ns=receive
        )
        self.writer.write_switching(sync, batch.switching)
        self.samples["encoder"] += len(batch.counts)
        self.monitor.add_angle(self._session_s(sync), unwrapped, batch.switching, batch.dropped)

    def _write_laser(self, batch: DisplacementBatch) -> None:
        self.dropped["laser"] += batch.dropped
        if self._laser_zero_mm is None:
            self._held_laser.append(batch)
            return
        self._write_laser_now(batch)

    def _release_held_laser(self) -> None:
        """The support is at rest until the output goes on: take the zero from those values."""
        if self._laser_zero_mm is None:
            readings = [b.displacement_mm[b.flags == 0] for b in self._held_laser]
            good = np.concatenate(readings) if readings else np.empty(0)
            if len(good) == 0:
                if self._held_laser:
                    self.on_fault("the laser gave no good value at rest: cannot zero it")
                self._laser_zero_mm = math.nan
            else:
                self._laser_zero_mm = float(np.median(good))
        held, self._held_laser = self._held_laser, []
        for batch in held:
            self._write_laser_now(batch)

    def _write_laser_now(self, batch: DisplacementBatch) -> None:
        if len(batch.digits) == 0:
            self.monitor.add_displacement(np.empty(0), np.empty(0), np.empty(0), batch.dropped)
            return
        arrival = _arrival_ns(
            batch.host_time_ns, batch.byte_offset, batch.junk_bytes, self._laser_byte_s
        )
        receive = self.clock.from_monotonic(arrival)
        if self._laser_slots is None:
            self._laser_slots = SlotResync(batch.sample_period_s, self._laser_sync)
        if self._unplaced is None:
            self._unplaced = (batch, receive)
        else:
            held, held_receive = self._unplaced
            self._unplaced = (_merge(held, batch), np.concatenate([held_receive, receive]))
        self._write_placed(self._laser_slots.update(batch.sample_index, receive, batch.resync))

    def _write_placed(self, placed: list[Settled]) -> None:
        """Write the laser values the slot resync has placed, oldest first."""
        for part in placed:
            assert self._unplaced is not None and self._laser_zero_mm is not None
            held, held_receive = self._unplaced
            batch = _rows(held, 0, part.count)
            receive = held_receive[: part.count]
            rest = len(held_receive) - part.count
            self._unplaced = (
                (_rows(held, part.count, len(held_receive)), held_receive[part.count :])
                if rest
                else None
            )
            support_mm = self._mount.direction * (batch.displacement_mm - self._laser_zero_mm)
            support_mm = np.where(batch.flags == 0, support_mm, np.nan)
            self.writer.write_laser(
                part.synced_ns,
                part.device_s,
                batch.digits,
                support_mm,
                batch.flags,
                receive_time_ns=receive,
            )
            lost = int(part.lost.sum())
            self.dropped["laser"] += lost
            for row in np.flatnonzero(batch.junk_bytes > 0).tolist():
                junk, slots = int(batch.junk_bytes[row]), int(part.lost[row])
                own = self._laser_value_bytes * slots
                self._burst("laser", int(part.synced_ns[row]), junk, slots, own)
            self.samples["laser"] += part.count
            self.monitor.add_displacement(
                self._session_s(part.synced_ns), support_mm, batch.flags, batch.dropped + lost
            )

    def _burst(self, stream: str, time_ns: int, junk: int, lost: int, own: int) -> None:
        """One corruption burst: an event, and the counts. `own`: the bytes its lost samples
        took on the wire (the encoder's junk has them out already); junk beyond them was
        inserted, short of them lost."""
        inserted, lost_bytes = max(0, junk - own), max(0, own - junk)
        self.bursts[stream] += 1
        self.inserted_bytes[stream] += inserted
        self.lost_bytes[stream] += lost_bytes
        detail = {
            "stream": stream,
            "junk_bytes": junk,
            "inserted_bytes": inserted,
            "lost_bytes": lost_bytes,
            "samples_lost": lost,
        }
        self.writer.write_event(time_ns, "line_corruption", detail)
