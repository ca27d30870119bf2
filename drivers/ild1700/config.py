"""Configuration of the ILD1700 laser (configs/instruments/ild1700.toml)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from rig.config.loading import StrictModel, load_toml_config


class ILD1700Config(StrictModel):
    """The Micro-Epsilon ILD1700 on an RS422/USB converter."""

    port: str = Field(
        "/dev/ttyUSB0",
        min_length=1,
        description="serial device (prefer /dev/serial/by-id/...) or a pyserial URL",
    )
    baud: Literal[115200, 57600, 19200, 9600] = Field(
        115200,
        description="the sensor's current baud (factory 115200; 8N1 is UNCERTAIN for the 1700,"
        " taken from the ILD1402) [baud]",
    )
    measuring_range_mm: float = Field(
        20.0,
        gt=0,
        le=1000,
        description="MR of the sensor model, e.g. 20 for an ILD1700-20 (read the label) [mm]",
    )
    measuring_rate_hz: Literal[2500, 1250, 625, 312.5] = Field(
        2500, description="SET_SPEED: the sensor's measuring rate [Hz]"
    )
    output: Literal["binary", "ascii"] = Field(
        "binary", description="ASCII_OUTPUT: 2-byte binary values or 6-byte ASCII records"
    )
    switch_laser_on: bool = Field(
        False,
        description="send LASER_ON when starting (works only with pin 9 tied to GND; the"
        " sensor refuses it otherwise)",
    )
    reply_timeout_s: float = Field(
        0.5, gt=0, le=30, description="time a command's reply may take [s]"
    )
    startup_timeout_s: float = Field(
        12.0,
        gt=0,
        le=60,
        description="how long open() keeps asking a sensor that is still booting (it ignores"
        " commands for up to 10 s after power-on) [s]",
    )
    stall_timeout_s: float = Field(
        1.0, gt=0, description="silence while streaming after which read() raises [s]"
    )
    max_step_digits: int = Field(
        400,
        ge=0,
        le=16383,
        description="largest change between two values the target can make at the output"
        " rate; a value that jumps further from both neighbours is junk, not a measurement"
        " (400 digits: 0.5 mm of a 20 mm range in 0.4 ms, 1.2 m/s); 0: no check [digits]",
    )
    smr_first_valid: int = Field(
        161,
        ge=0,
        le=16383,
        description="first digit value inside the range (SMR); below is the SMR reserve"
        " (UNCERTAIN for the 1700: from the ILD1402 and the shared formula)",
    )
    emr_last_valid: int = Field(
        16207,
        ge=0,
        le=16368,
        description="last digit value inside the range (EMR); above, up to 16368, is the EMR"
        " reserve (UNCERTAIN for the 1700, as smr_first_valid)",
    )

    @model_validator(mode="after")
    def _range_is_ordered(self) -> ILD1700Config:
        if self.smr_first_valid >= self.emr_last_valid:
            raise ValueError("smr_first_valid must be below emr_last_valid")
        return self

    @property
    def output_period_s(self) -> float:
        """Time between values on the wire. The sensor skips values when the line is too slow:
        every n-th goes out, n = int(b·11·rate/baud) + 1 with b = 2 (binary) or 6 (ASCII).
        UNCERTAIN: that is the ILD1402's formula; the 1700's page was not available."""
        bytes_per_value = 2 if self.output == "binary" else 6
        every = int(bytes_per_value * 11 * self.measuring_rate_hz / self.baud) + 1
        return every / self.measuring_rate_hz


def load_ild1700_config(path: str | Path) -> ILD1700Config:
    return load_toml_config(path, ILD1700Config)
