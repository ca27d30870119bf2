"""The ILD1700 driver: commands and replies over the serial port, then the value stream.

Robust order (docs/instruments.md §2.7): stop the output first (DAT_OUT_OFF), throw away what
is still in flight, configure (output type RS422, speed, binary/ASCII, optionally laser on),
then start the output (DAT_OUT_ON). Replies are found anywhere in the input (UNCERTAIN whether
the 1700 keeps streaming values around them), and the bytes around a reply go to the value
decoder while streaming. One command at a time: the manual says to wait for each reply.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from drivers.ild1700.config import ILD1700Config
from drivers.ild1700.protocol import (
    COMMANDS,
    OUTPUT_TYPE_RS422,
    SPEED_CODES,
    Reply,
    encode_command,
    parse_info,
    split_replies,
)
from drivers.ild1700.values import (
    AsciiValueDecoder,
    BinaryValueDecoder,
    LaserValues,
    digits_to_mm,
    flags_of,
)
from drivers.interfaces import DisplacementBatch, InstrumentError, InstrumentTimeout
from drivers.read_log import ReadLog
from drivers.serial_link import SerialLink

log = logging.getLogger(__name__)

_SETTLE_S = 0.05  # quiet time after DAT_OUT_OFF before the input counts as drained


class ILD1700:
    """A `DisplacementSource`."""

    def __init__(
        self, config: ILD1700Config, clock_ns: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self.config = config
        self._clock_ns = clock_ns
        self._link = SerialLink("ILD1700", config.port, config.baud)
        self._pending = b""  # a possible start of a reply, waiting for more bytes
        self._decoder: BinaryValueDecoder | AsciiValueDecoder | None = None
        self._streaming = False
        self._held: list[LaserValues] = []
        self._reads = ReadLog()
        self._last_byte_s = 0.0

    # -- commands ---------------------------------------------------------------------------

    def open(self) -> None:
        """Open the port and bring the sensor to a quiet state (output off). A sensor that is
        still booting ignores commands, so DAT_OUT_OFF is repeated until it answers."""
        if self._link.is_open:
            return
        self._link.open()
        deadline = time.monotonic() + self.config.startup_timeout_s
        while True:
            try:
                self.command("DAT_OUT_OFF")
                break
            except InstrumentTimeout:
                if time.monotonic() >= deadline:
                    self._link.close()
                    raise InstrumentTimeout(
                        f"ILD1700 on {self.config.port}: no reply to DAT_OUT_OFF within"
                        f" {self.config.startup_timeout_s} s (powered? right port? sensor at"
                        f" {self.config.baud} baud?)"
                    ) from None
        self._drain()

    def _drain(self) -> None:
        """Throw away values still in flight after the output was stopped."""
        self._link.read_until_quiet(_SETTLE_S, limit_s=1.0)
        self._link.discard_input()
        self._pending = b""

    def close(self) -> None:
        self._streaming = False
        self._link.close()

    def command(self, name: str, *data: int) -> Reply:
        """Send one command and wait for its reply. Raises InstrumentError on an error reply
        and InstrumentTimeout when none comes."""
        code = COMMANDS[name]
        self._link.write(encode_command(code, tuple(data)))
        deadline = time.monotonic() + self.config.reply_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise InstrumentTimeout(
                    f"ILD1700 on {self.config.port}: no reply to {name} within"
                    f" {self.config.reply_timeout_s} s"
                )
            burst = self._link.read_burst(min(left, 0.05))
            if not burst:
                continue
            for reply in self._take(burst):
                if reply.command != code:
                    log.warning("ILD1700: ignoring a stray reply to 0x%04X", reply.command)
                    continue
                if reply.error:
                    raise InstrumentError(f"ILD1700 refused {name}{list(data)}: {reply.error_text}")
                return reply

    def _take(self, burst: bytes) -> list[Reply]:
        """Split a burst into replies and stream bytes; stream bytes go to the decoder while
        the output runs (so values around a reply are not lost), else they are dropped. A
        read's byte offsets then count its stream bytes only."""
        split = split_replies(self._pending + burst)
        self._pending = split.tail
        if self._streaming and self._decoder is not None and split.stream:
            self._reads.record(len(split.stream), self._clock_ns())
            self._last_byte_s = time.monotonic()
            self._held.append(self._decoder.feed(split.stream))
        return split.replies

    def info(self) -> dict[str, str]:
        """GET_INFO's fields (name → value, names lower-case)."""
        return parse_info(self.command("GET_INFO").data_bytes())

    def identify(self) -> str:
        fields = self.info()
        model = next((v for k, v in fields.items() if k.startswith("ild")), "")
        parts = [
            f"{name} {fields[key]}"
            for name, key in (
                ("range", "range"),
                ("software", "softwareversion"),
                ("serial", "serialnumber"),
                ("article", "articlenumber"),
            )
            if key in fields
        ]
        head = f"ILD1700 {model}".strip()
        return f"{head} ({', '.join(parts)})" if parts else head

    # -- stream -----------------------------------------------------------------------------

    def start(self) -> None:
        """Stop, drain, configure, then start the value stream."""
        config = self.config
        self._streaming = False
        self.command("DAT_OUT_OFF")
        self._drain()
        self.command("SET_OUTPUTTYP", OUTPUT_TYPE_RS422)
        self.command("SET_SPEED", SPEED_CODES[float(config.measuring_rate_hz)])
        self.command("ASCII_OUTPUT", 1 if config.output == "ascii" else 0)
        if config.switch_laser_on:
            self.command("LASER_ON")
        # The output is off and drained, so the stream will start on a value's first byte.
        self._decoder = (
            BinaryValueDecoder(config.max_step_digits)
            if config.output == "binary"
            else AsciiValueDecoder(starts_on_record=True)
        )
        self._reads = ReadLog()
        self._held = []
        self._last_byte_s = time.monotonic()
        self._streaming = True
        self.command("DAT_OUT_ON")

    def stop(self) -> None:
        """Stop the stream. Values that arrived before the reply stay for `read()`."""
        try:
            self.command("DAT_OUT_OFF")
        finally:
            self._streaming = False

    def read(self, timeout_s: float) -> DisplacementBatch:
        """Values that arrived within `timeout_s`. After `stop()` it returns what came before
        the stop, then empty batches, without touching the port."""
        if self._decoder is None:
            raise InstrumentError("ILD1700: read() before start()")
        if not self._streaming:
            parts, self._held = self._held, []
            return self._batch(parts)
        burst = self._link.read_burst(timeout_s)
        if burst:
            self._take(burst)
        elif time.monotonic() - self._last_byte_s > self.config.stall_timeout_s:
            raise InstrumentTimeout(
                f"ILD1700 on {self.config.port}: no values for"
                f" {time.monotonic() - self._last_byte_s:.1f} s"
            )
        parts, self._held = self._held, []
        return self._batch(parts)

    def _batch(self, parts: list[LaserValues]) -> DisplacementBatch:
        config = self.config
        values = LaserValues.joined(parts)
        digits = values.digits
        flags = flags_of(digits, values.suspect, config.smr_first_valid, config.emr_last_valid)
        millimetres = np.where(flags == 0, digits_to_mm(digits, config.measuring_range_mm), np.nan)
        host_time_ns, byte_offset = self._reads.tag(values.stream_end)
        return DisplacementBatch(
            host_time_ns=host_time_ns,
            byte_offset=byte_offset,
            digits=digits,
            displacement_mm=millimetres,
            flags=flags,
            sample_index=values.sample_index,
            sample_period_s=config.output_period_s,
            dropped=0,  # the bytes never tell how many were lost: `resync` marks where
            resync=values.resync,
            junk_bytes=values.junk_bytes,
        )
