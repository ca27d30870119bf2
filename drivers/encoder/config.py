"""Configuration of the encoder board (configs/instruments/encoder.toml)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from drivers.encoder.legacy import SKETCH_LINE_PERIOD_US
from rig.config.loading import StrictModel, load_toml_config

EncoderProtocolName = Literal["legacy-a7", "rigenc-v1"]


class LegacyStreamConfig(StrictModel):
    """The thesis sketch (table A.7)."""

    baud: int = Field(115200, gt=0, description="Serial.begin rate of the sketch [baud]")
    max_step_ms: int = Field(
        2000,
        ge=10,
        le=59_000,
        description="largest forward step of the board clock between good lines; a line further"
        " on is rejected until `resync_lines` agree [ms]",
    )
    resync_lines: int = Field(
        3, ge=2, le=100, description="agreeing off-clock lines needed to re-anchor the clock"
    )
    glitch_ms: int = Field(
        3,
        ge=0,
        le=50,
        description="how long after a second boundary a line may mix the old and the new second"
        " (mins(), secs() and tim() read millis() one after another) [ms]",
    )
    switching_threshold: int = Field(
        512, ge=1, le=1023, description="A3 reading at or above which the relay counts as on"
    )
    uptime_hint_ms: int = Field(
        0,
        ge=0,
        description="the board's uptime is at least this at the first line; 0 for a board that"
        " was reset when the port opened (an Uno is) [ms]",
    )
    line_period_us: int = Field(
        SKETCH_LINE_PERIOD_US,
        ge=100,
        le=1_000_000,
        description="loop period of the sketch the decoder starts from, until it has learned"
        " the board's own from the stream; it counts lines lost in a gap in periods (thesis:"
        " about 370 lines/s; the sketch as printed ran at 3124 µs on simavr) [µs]",
    )


class RigEncStreamConfig(StrictModel):
    """The `rigenc-v1` firmware (drivers/firmware/rig_encoder)."""

    baud: int = Field(1_000_000, gt=0, description="Serial.begin rate of the firmware [baud]")
    max_gap_slots: int = Field(
        120_000,
        ge=1,
        description="largest sequence gap accepted without resynchronising [slots]",
    )
    min_period_us: int = Field(
        50, ge=1, description="shortest plausible time per slot (20 kHz) [µs]"
    )
    max_period_us: int = Field(
        20_000, ge=1, description="longest plausible time per slot (50 Hz) [µs]"
    )
    resync_frames: int = Field(
        3, ge=2, le=100, description="agreeing off-sequence frames needed to re-anchor"
    )

    @model_validator(mode="after")
    def _fits_the_timestamp(self) -> RigEncStreamConfig:
        if self.min_period_us > self.max_period_us:
            raise ValueError("min_period_us must not exceed max_period_us")
        if self.max_gap_slots * self.max_period_us >= 2**32:
            raise ValueError("max_gap_slots · max_period_us must stay below 2^32 µs (t_us wraps)")
        return self


class EncoderConfig(StrictModel):
    """The Arduino Uno reading the AEAT-6012 and the switching signal on A3."""

    port: str = Field(
        "/dev/ttyACM0",
        min_length=1,
        description="serial device (prefer /dev/serial/by-id/...) or a pyserial URL",
    )
    protocol: Literal["auto", "legacy-a7", "rigenc-v1"] = Field(
        "auto", description="what the board speaks; auto detects it from the first bytes"
    )
    detect_order: tuple[EncoderProtocolName, ...] = Field(
        ("rigenc-v1", "legacy-a7"),
        min_length=1,
        description="protocols tried by auto detection, each at its own baud",
    )
    detect_timeout_s: float = Field(
        3.0,
        gt=0,
        le=60,
        description="time to recognise a protocol; opening the port resets an Uno, whose"
        " bootloader runs first [s]",
    )
    detect_min_samples: int = Field(
        4, ge=1, le=1000, description="good samples that identify a protocol"
    )
    stall_timeout_s: float = Field(
        2.0, gt=0, description="silence after which read() raises InstrumentTimeout [s]"
    )
    zero_count_12bit: float = Field(
        0.0,
        ge=0,
        lt=4096,
        description="AEAT 12-bit reading with the pendulum hanging at rest (θ = 0) [counts]",
    )
    direction: Literal[1, -1] = Field(1, description="+1 if the counts grow with θ, else -1")
    legacy: LegacyStreamConfig = LegacyStreamConfig()
    rigenc: RigEncStreamConfig = RigEncStreamConfig()

    def baud_of(self, protocol: EncoderProtocolName) -> int:
        return self.legacy.baud if protocol == "legacy-a7" else self.rigenc.baud


def load_encoder_config(path: str | Path) -> EncoderConfig:
    return load_toml_config(path, EncoderConfig)
