"""The Wavetek 75 driver over PyVISA: command letters from the configured table, written with
explicit terminations.

Reads: the generator answers nothing to its commands (it is not SCPI; no query is known), so
the driver never reads after a command. This also sidesteps the pyvisa-py GPIB caveat
(docs/instruments.md §5): a GPIB read there ends only on EOI, a byte count or a timeout, and an old
instrument that does not assert EOI makes every terminated read time out. If a query is
configured (`commands.identify_query`), set `reply_bytes` to read its reply by count on GPIB.

An upload therefore cannot be verified: `UploadReport.verified` is None and says so.
"""

from __future__ import annotations

import logging

import numpy as np
import pyvisa

from drivers.interfaces import InstrumentError, InstrumentTimeout, UploadProgress, UploadReport
from drivers.wavetek75.config import CommandSpec, Wavetek75Config

log = logging.getLogger(__name__)

_NOT_VERIFIABLE = (
    "not verified: the Wavetek 75 has no known read-back of its waveform memory"
    " (manual table 3.4 not found)"
)


class Wavetek75:
    """A `WaveformGenerator`."""

    def __init__(self, config: Wavetek75Config) -> None:
        self.config = config
        self._manager: pyvisa.ResourceManager | None = None
        self._instrument: pyvisa.resources.MessageBasedResource | None = None
        self._warned: set[str] = set()

    # -- connection -------------------------------------------------------------------------

    def open(self) -> None:
        if self._instrument is not None:
            return
        config = self.config
        try:
            self._manager = pyvisa.ResourceManager(config.visa_library)
            self._instrument = self._manager.open_resource(
                config.resource,
                write_termination=config.write_termination,
                read_termination=config.read_termination,
                timeout=config.timeout_ms,
            )
        except (pyvisa.Error, OSError, ValueError) as error:
            self.close()
            raise InstrumentError(f"Wavetek 75: cannot open {config.resource}: {error}") from None

    def close(self) -> None:
        instrument, self._instrument = self._instrument, None
        manager, self._manager = self._manager, None
        for handle in (instrument, manager):
            if handle is None:
                continue
            try:
                handle.close()
            except (pyvisa.Error, OSError) as error:  # already gone: nothing to release
                log.debug("Wavetek 75: closing %s: %s", self.config.resource, error)

    def identify(self) -> str:
        query = self.config.commands.identify_query
        if query is None:
            return f"Wavetek 75 at {self.config.resource} (no identity query known)"
        self._write(self._render("identify_query", query))
        return f"Wavetek 75 at {self.config.resource}: {self._read_reply()}"

    def capabilities(self) -> dict[str, object]:
        config = self.config
        table = config.commands
        names = [name for name in type(table).model_fields if getattr(table, name) is not None]
        return {
            "memory_points": config.memory_points,
            "memory_points_uncertain": True,
            "point_rate_hz": (config.min_point_rate_hz, config.max_point_rate_hz),
            "levels": {"on": config.level_on, "off": config.level_off},
            "confirmed_commands": [n for n in names if getattr(table, n).confirmed],
            "unconfirmed_commands": [n for n in names if not getattr(table, n).confirmed],
            "upload_verifiable": False,
        }

    # -- transport --------------------------------------------------------------------------

    def _require(self) -> pyvisa.resources.MessageBasedResource:
        if self._instrument is None:
            raise InstrumentError("Wavetek 75: not open")
        return self._instrument

    def _write(self, message: str) -> int:
        instrument = self._require()
        try:
            return instrument.write(message)
        except pyvisa.errors.VisaIOError as error:
            if error.error_code == pyvisa.constants.StatusCode.error_timeout:
                raise InstrumentTimeout(
                    f"Wavetek 75 at {self.config.resource}: write timed out"
                ) from None
            raise InstrumentError(f"Wavetek 75 at {self.config.resource}: {error}") from None
        except (pyvisa.Error, OSError) as error:
            raise InstrumentError(
                f"Wavetek 75 at {self.config.resource}: connection lost ({error})"
            ) from None

    def _read_reply(self) -> str:
        instrument = self._require()
        try:
            if self.config.reply_bytes is not None:
                raw = instrument.read_bytes(self.config.reply_bytes)
                return raw.decode("ascii", errors="replace").strip()
            return instrument.read().strip()
        except pyvisa.errors.VisaIOError as error:
            raise InstrumentTimeout(
                f"Wavetek 75 at {self.config.resource}: no reply ({error.abbreviation})"
            ) from None
        except (pyvisa.Error, OSError) as error:
            raise InstrumentError(
                f"Wavetek 75 at {self.config.resource}: connection lost ({error})"
            ) from None

    def _render(
        self, name: str, spec: CommandSpec, value: float | None = None, text: str | None = None
    ) -> str:
        """The command's text, after checking that it may be sent."""
        if not spec.confirmed:
            if not self.config.allow_unconfirmed:
                raise InstrumentError(
                    f"Wavetek 75: command {name} ({spec.text!r}) is not confirmed and"
                    f" allow_unconfirmed is false ({spec.source})"
                )
            if name not in self._warned:
                self._warned.add(name)
                log.warning(
                    "Wavetek 75: sending unconfirmed %s %r: %s", name, spec.text, spec.source
                )
        return spec.render(value=value, text=text)

    def send(self, name: str, value: float | None = None, text: str | None = None) -> None:
        """Send one command of the table by name."""
        spec = getattr(self.config.commands, name, None)
        if not isinstance(spec, CommandSpec):
            raise InstrumentError(f"Wavetek 75: no command {name!r} in the table")
        self._write(self._render(name, spec, value=value, text=text))

    # -- operations -------------------------------------------------------------------------

    def reset(self) -> None:
        self.send("reset")

    def execute(self) -> None:
        self.send("execute")

    def trigger(self, asserted: bool) -> None:
        self.send("trigger_on" if asserted else "trigger_off")

    def output(self, on: bool) -> None:
        self.send("output_on" if on else "output_off")

    def display(self, text: str) -> None:
        """Write text to the front-panel display (no quotes, printable ASCII)."""
        if not text.isascii() or not text.isprintable() or '"' in text or "'" in text:
            raise InstrumentError(
                f"Wavetek 75: display text must be printable ASCII without quotes: {text!r}"
            )
        self.send("display", text=text)

    def set_point_rate(self, hz: float) -> None:
        """The sample frequency: the rate at which the generator steps through its points."""
        config = self.config
        if not config.min_point_rate_hz <= hz <= config.max_point_rate_hz:
            raise InstrumentError(
                f"Wavetek 75: point rate {hz} Hz outside {config.min_point_rate_hz}"
                f"..{config.max_point_rate_hz} Hz"
            )
        self.send("point_rate", value=hz)

    def upload(self, levels: np.ndarray, progress: UploadProgress | None = None) -> UploadReport:
        """Write switching points (0 off, 1 on) into waveform memory from address 0, in
        messages of `chunk_points` points, calling `progress(sent, total)` after each."""
        config = self.config
        levels = np.asarray(levels)
        if levels.ndim != 1 or not 1 <= len(levels) <= config.memory_points:
            raise InstrumentError(
                f"Wavetek 75: a waveform needs 1..{config.memory_points} points, got shape"
                f" {levels.shape}"
            )
        if not np.isin(levels, (0, 1)).all():
            raise InstrumentError("Wavetek 75: switching points must be 0 or 1")
        table = config.commands
        bytes_sent = 0
        if config.upload_sets_start_address:
            message = self._render("start_address", table.start_address, value=0)
            self._write(message)
            bytes_sent += len(message) + len(config.write_termination)
        on = self._render("point", table.point, value=config.level_on)
        off = self._render("point", table.point, value=config.level_off)
        total = len(levels)
        chunks = 0
        for first in range(0, total, config.chunk_points):
            chunk = levels[first : first + config.chunk_points]
            message = "".join(on if level else off for level in chunk)
            self._write(message)
            bytes_sent += len(message) + len(config.write_termination)
            chunks += 1
            if progress is not None:
                progress(first + len(chunk), total)
        return UploadReport(
            points=total, chunks=chunks, bytes_sent=bytes_sent, verified=None, note=_NOT_VERIFIABLE
        )
