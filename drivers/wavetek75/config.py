"""Configuration of the Wavetek 75 (configs/instruments/wavetek75.toml), including its command
table. Only two pages of the remote-programming chapter were found (manual §3.31,
docs/instruments.md §4), so each command says whether it is confirmed by them or a guess to be
checked against the manual's table 3.4 on the real instrument."""

from __future__ import annotations

import string
from pathlib import Path

from pydantic import Field, field_validator, model_validator

from rig.config.loading import StrictModel, load_toml_config


class CommandSpec(StrictModel):
    """One command as text. `{value}` is replaced by a number (with a format spec, e.g.
    `{value:5.0f}`), `{text}` by the display text."""

    text: str = Field(min_length=1, description="the characters sent, with placeholders")
    confirmed: bool = Field(description="the found manual pages confirm this command")
    source: str = Field("", description="where it comes from, and what is uncertain")

    @field_validator("text")
    @classmethod
    def _known_placeholders(cls, text: str) -> str:
        names = {name for _, name, _, _ in string.Formatter().parse(text) if name is not None}
        if not names <= {"value", "text"}:
            raise ValueError(f"only {{value}} and {{text}} placeholders are allowed: {text!r}")
        return text

    @property
    def prefix(self) -> str:
        """The letters before the first placeholder (what a listener matches on)."""
        return self.text.split("{", 1)[0]

    def render(self, value: float | None = None, text: str | None = None) -> str:
        return self.text.format(value=value, text=text)


def _spec(text: str, confirmed: bool, source: str) -> CommandSpec:
    return CommandSpec(text=text, confirmed=confirmed, source=source)


_PAGES = "manual 3.31 (pp. 58-59)"


class CommandTable(StrictModel):
    """The letters the driver sends. Defaults: what docs/instruments.md §4 knows."""

    execute: CommandSpec = _spec("I", True, f"{_PAGES}: action command Execute")
    reset: CommandSpec = _spec("Z", True, f"{_PAGES}: action command Reset (remote state only)")
    trigger_on: CommandSpec = _spec("J", True, f"{_PAGES}: manual trigger asserted")
    trigger_off: CommandSpec = _spec("H", True, f"{_PAGES}: manual trigger unasserted")
    clear_breakpoints: CommandSpec = _spec("Y", True, f"{_PAGES}: clear all break points")
    display: CommandSpec = _spec('"{text}"', True, f"{_PAGES}: quoted text goes to the display")
    point: CommandSpec = _spec(
        "L{value:5.0f},",
        False,
        "the thesis wrote waveforms as fprintf('L%5.0f,') text sent from NI MAX; that L sets"
        " the point at the current address and advances it is inferred, not confirmed",
    )
    start_address: CommandSpec = _spec(
        "A{value:.0f}",
        False,
        "GUESS: the start-address letter is not in the found pages; set"
        " upload_sets_start_address = false to rely on the address the generator is at",
    )
    point_rate: CommandSpec = _spec(
        "F{value:.6g}",
        False,
        "GUESS: the manual calls the frequency the 'sample frequency' (a clock for the points),"
        " but its letter is not in the found pages",
    )
    output_on: CommandSpec = _spec("O1", False, "GUESS: the output letter is not in the pages")
    output_off: CommandSpec = _spec("O0", False, "GUESS: the output letter is not in the pages")
    identify_query: CommandSpec | None = Field(
        None, description="a query that makes the generator answer (none known: not SCPI)"
    )


class Wavetek75Config(StrictModel):
    """The Wavetek 75 behind a VISA resource."""

    resource: str = Field(
        "GPIB0::9::INSTR",
        min_length=1,
        description="VISA resource: GPIB0::9::INSTR on the rig (linux-gpib, or a Prologix"
        " PRLGX-... resource), TCPIP::127.0.0.1::PORT::SOCKET for the twin",
    )
    visa_library: str = Field("@py", description="PyVISA backend; @py is pyvisa-py")
    timeout_ms: int = Field(2000, gt=0, le=600_000, description="I/O timeout [ms]")
    write_termination: str = Field(
        "\n",
        description="appended to every message (UNCERTAIN what the generator expects; GPIB"
        " also asserts EOI on the last byte)",
    )
    read_termination: str = Field(
        "\n", description="ends replies to a configured query (UNCERTAIN; see reply_bytes)"
    )
    reply_bytes: int | None = Field(
        None,
        ge=1,
        description="read replies by this byte count instead of the termination; needed on"
        " GPIB with pyvisa-py, whose reads end only on EOI, a count or a timeout",
    )
    memory_points: int = Field(
        2048,
        ge=16,
        le=65536,
        description="waveform memory [points] (thesis 3.3 says 2096, maybe 2048: UNCERTAIN;"
        " the smaller is the safe default)",
    )
    chunk_points: int = Field(64, ge=1, le=4096, description="points per message of an upload")
    level_on: float = Field(1000.0, description="point value that switches the relay on (thesis)")
    level_off: float = Field(0.0, description="point value that switches it off (thesis)")
    min_point_rate_hz: float = Field(
        1e-3, gt=0, description="lowest sample frequency accepted (UNCERTAIN) [Hz]"
    )
    max_point_rate_hz: float = Field(
        2e6, gt=0, description="highest sample frequency accepted (UNCERTAIN) [Hz]"
    )
    upload_sets_start_address: bool = Field(
        True, description="an upload first sends start_address 0 (a guessed command)"
    )
    allow_unconfirmed: bool = Field(
        True,
        description="send commands not confirmed by the manual pages (logged once each);"
        " false refuses them",
    )
    commands: CommandTable = CommandTable()

    @model_validator(mode="after")
    def _rates_are_ordered(self) -> Wavetek75Config:
        if self.min_point_rate_hz >= self.max_point_rate_hz:
            raise ValueError("min_point_rate_hz must be below max_point_rate_hz")
        return self


def load_wavetek75_config(path: str | Path) -> Wavetek75Config:
    return load_toml_config(path, Wavetek75Config)
