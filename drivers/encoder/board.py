"""The encoder board driver: an Arduino Uno streaming the AEAT-6012 angle and the relay's
switching signal over USB serial, in either protocol (`legacy-a7` or `rigenc-v1`). It knows the
port and the bytes; what the samples mean for a session is not its business."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from drivers.encoder.angle import AngleUnwrapper
from drivers.encoder.config import EncoderConfig, EncoderProtocolName
from drivers.encoder.legacy import LegacyLineDecoder
from drivers.encoder.rigenc import FRAME_LENGTH, RigEncDecoder
from drivers.encoder.samples import EncoderSamples
from drivers.interfaces import AngleBatch, InstrumentError, InstrumentTimeout
from drivers.read_log import ReadLog
from drivers.serial_link import SerialLink

Decoder = LegacyLineDecoder | RigEncDecoder


def make_decoder(protocol: EncoderProtocolName, config: EncoderConfig) -> Decoder:
    """A fresh decoder for `protocol` with the configured checks."""
    if protocol == "legacy-a7":
        legacy = config.legacy
        return LegacyLineDecoder(
            max_step_ms=legacy.max_step_ms,
            resync_lines=legacy.resync_lines,
            glitch_ms=legacy.glitch_ms,
            switching_threshold=legacy.switching_threshold,
            uptime_hint_ms=legacy.uptime_hint_ms,
            line_period_us=legacy.line_period_us,
        )
    rigenc = config.rigenc
    return RigEncDecoder(
        max_gap_slots=rigenc.max_gap_slots,
        min_period_us=rigenc.min_period_us,
        max_period_us=rigenc.max_period_us,
        resync_frames=rigenc.resync_frames,
    )


class _JunkCounter:
    """Bytes between consecutive samples beyond what the samples between them took (their own
    and the lost ones'): noise that is no part of the board's stream. A `rigenc-v1` frame is
    14 bytes; a sketch line's length is taken from the last two lines that followed each other
    (it changes by a digit now and then, so the legacy figure is an estimate)."""

    def __init__(self, sample_bytes: int | None = None) -> None:
        self._fixed = sample_bytes
        self._sample_bytes = sample_bytes or 0
        self._last: tuple[int, int] | None = None  # (stream end, sequence) of the last sample

    def between(self, ends: np.ndarray, sequence: np.ndarray) -> np.ndarray:
        if not len(ends):
            return np.zeros(0, dtype=np.int64)
        if self._last is None:
            self._last = (int(ends[0]), int(sequence[0]))
        gap = np.diff(np.concatenate([[self._last[0]], ends]))
        slots = np.diff(np.concatenate([[self._last[1]], sequence]))
        self._last = (int(ends[-1]), int(sequence[-1]))
        if self._fixed is not None:
            size = np.full(len(gap), self._fixed)
        else:  # the last gap of one line before each sample (forward-filled)
            clean = slots == 1
            last_clean = np.maximum.accumulate(np.where(clean, np.arange(len(gap)), -1))
            size = np.where(last_clean >= 0, gap[np.maximum(last_clean, 0)], self._sample_bytes)
            if clean.any():
                self._sample_bytes = int(gap[np.flatnonzero(clean)[-1]])
        return np.maximum(gap - slots * size, 0).astype(np.int64)


def _concatenate(parts: list[EncoderSamples]) -> EncoderSamples:
    return EncoderSamples(
        stream_end=np.concatenate([p.stream_end for p in parts]),
        device_time_s=np.concatenate([p.device_time_s for p in parts]),
        counts=np.concatenate([p.counts for p in parts]),
        switching=np.concatenate([p.switching for p in parts]),
        sequence=np.concatenate([p.sequence for p in parts]),
        dropped=sum(p.dropped for p in parts),
    )


class EncoderBoard:
    """An `AngleSource`. `open()` finds the protocol (or uses the configured one) and keeps the
    samples decoded while detecting, so the first `read()` returns them."""

    def __init__(
        self, config: EncoderConfig, clock_ns: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self.config = config
        self._clock_ns = clock_ns
        self._link: SerialLink | None = None
        self._protocol: EncoderProtocolName | None = None
        self._decoder: Decoder | None = None
        self._reads = ReadLog()
        self._unwrapper: AngleUnwrapper | None = None
        self._held: list[EncoderSamples] = []
        self._last_byte_s = 0.0
        self._junk = _JunkCounter()

    # -- connection -------------------------------------------------------------------------

    def open(self) -> None:
        if self._link is not None:
            return
        config = self.config
        candidates = config.detect_order if config.protocol == "auto" else (config.protocol,)
        tried = []
        for protocol in candidates:
            decoder = make_decoder(protocol, config)
            decoder.feed(b"")  # compile it now (seconds on a first run), not on the clock
            link = SerialLink("encoder board", config.port, config.baud_of(protocol))
            link.open()
            reads, held, received = self._detect(link, decoder)
            if held is not None:
                self._link, self._protocol, self._decoder = link, protocol, decoder
                self._reads, self._held = reads, held
                self._junk = _JunkCounter(FRAME_LENGTH if protocol == "rigenc-v1" else None)
                self._unwrapper = AngleUnwrapper(
                    decoder.counts_per_rev, config.zero_count_12bit, config.direction
                )
                self._last_byte_s = time.monotonic()
                return
            link.close()
            tried.append(
                f"{protocol} at {link.baud} baud: {len(received)} bytes"
                + (f" starting {received[:24].hex(' ')}" if received else "")
            )
        raise InstrumentTimeout(
            f"encoder board on {config.port}: no known protocol within"
            f" {config.detect_timeout_s} s ({'; '.join(tried)})"
        )

    def _detect(
        self, link: SerialLink, decoder: Decoder
    ) -> tuple[ReadLog, list[EncoderSamples] | None, bytes]:
        """Feed the port's bytes to `decoder` until it has found enough good samples; the
        samples (None if too few came) and the first bytes seen."""
        reads = ReadLog()
        held: list[EncoderSamples] = []
        received = bytearray()
        found = 0
        deadline = time.monotonic() + self.config.detect_timeout_s
        while time.monotonic() < deadline:
            burst = link.read_burst(min(0.05, max(deadline - time.monotonic(), 0.0)))
            if not burst:
                continue
            reads.record(len(burst), self._clock_ns())
            received += burst[: max(0, 256 - len(received))]
            samples = decoder.feed(burst)
            held.append(samples)
            found += len(samples)
            if found >= self.config.detect_min_samples:
                return reads, held, bytes(received)
        return reads, None, bytes(received)

    def close(self) -> None:
        link, self._link = self._link, None
        if link is not None:
            link.close()

    def identify(self) -> str:
        if self._protocol is None:
            raise InstrumentError("encoder board: not open, protocol unknown")
        return self._protocol

    @property
    def counts_per_rev(self) -> int:
        if self._decoder is None:
            raise InstrumentError("encoder board: not open")
        return self._decoder.counts_per_rev

    # -- data -------------------------------------------------------------------------------

    def read(self, timeout_s: float) -> AngleBatch:
        if self._link is None or self._decoder is None:
            raise InstrumentError("encoder board: read() before open()")
        parts, self._held = self._held, []
        burst = self._link.read_burst(timeout_s)
        now = time.monotonic()
        if burst:
            self._last_byte_s = now
            self._reads.record(len(burst), self._clock_ns())
            parts.append(self._decoder.feed(burst))
        elif now - self._last_byte_s > self.config.stall_timeout_s:
            raise InstrumentTimeout(
                f"encoder board on {self.config.port}: no bytes for {now - self._last_byte_s:.1f}"
                f" s ({self._protocol})"
            )
        return self._batch(parts)

    def _batch(self, parts: list[EncoderSamples]) -> AngleBatch:
        assert self._decoder is not None and self._unwrapper is not None
        samples = _concatenate(parts) if parts else self._decoder.feed(b"")
        host_time_ns, byte_offset = self._reads.tag(samples.stream_end)
        return AngleBatch(
            host_time_ns=host_time_ns,
            byte_offset=byte_offset,
            device_time_s=samples.device_time_s,
            counts=samples.counts,
            angle_rad=self._unwrapper.convert(samples.counts),
            switching=samples.switching,
            sequence=samples.sequence,
            counts_per_rev=self._decoder.counts_per_rev,
            dropped=samples.dropped,
            junk_bytes=self._junk.between(samples.stream_end, samples.sequence),
        )
