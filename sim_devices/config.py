"""The twins' configuration (TOML in `configs/twins*.toml`): the plant, the three instruments,
and the faults to inject. Every quantity states its unit; values the instrument sources leave
open are marked UNCERTAIN in their description."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from rig.config.loading import StrictModel, load_toml_config
from rig.waveforms import WaveformSpec

EncoderProtocol = Literal["legacy-a7", "rigenc-v1"]
SerialDevice = Literal["encoder", "laser"]
Device = Literal["encoder", "laser", "awg"]


class Flick(StrictModel):
    """A hand flick of the pendulums: an impulse that adds to θ̇ at a plant time, or a time
    after the generator's output first goes on (as an experimenter flicks once the support
    moves: in a session it then falls at the same point of the recording however long the
    twins took to start)."""

    at_s: float | None = Field(None, ge=0, description="plant time of the flick [s]")
    after_output_on_s: float | None = Field(
        None, ge=0, description="time of the flick after the output first goes on [plant s]"
    )
    dtheta_dot_rad_s: float = Field(description="added angular velocity [rad/s]")

    @model_validator(mode="after")
    def _one_time(self) -> Flick:
        if (self.at_s is None) == (self.after_output_on_s is None):
            raise ValueError("give a flick either at_s or after_output_on_s")
        return self


class PlantConfig(StrictModel):
    rig_config: Path | None = Field(
        None,
        description="rig parameters TOML, its [[effects]] included (configs/rig-*.toml or the"
        " DIR/rig.toml rig identify wrote; relative paths are taken from the twins file's"
        " folder); none: the RigConfig defaults",
    )
    supply_voltage_v: float | None = Field(
        None, ge=0, le=60, description="override of the supply amplitude Vs [V]"
    )
    mains_frequency_hz: float | None = Field(
        None,
        gt=1,
        le=1000,
        description="override of the mains frequency [Hz]: a real grid runs up to about 0.2 Hz"
        " off nominal, and nothing on the rig measures it",
    )
    initial_state: tuple[float, float, float, float, float] | None = Field(
        None,
        description="(y [m], ẏ [m/s], θ [rad], θ̇ [rad/s], i [A]) at t = 0; none: hanging at rest",
    )
    flicks: tuple[Flick, ...] = Field((), description="scripted flicks")
    output_on_mains_phase_rad: float | None = Field(
        None,
        ge=-math.pi,
        le=math.pi,
        description="the output's first switch-on takes effect when the mains reaches this"
        " phase [rad], so a twin session is the same every time (on the rig it is random,"
        " and so can be the fate of a flick); none: when commanded",
    )
    effects: tuple[str, ...] = Field(
        (),
        description="effects of the identification library added to the simulated rig, as"
        " NAME[:param=value,...] (rig/identify/README.md), e.g."
        " magnetic_saturation:saturation=0.0045: dynamics and relay effects act on the plant,"
        " sensor effects on what the encoder and laser measure",
    )
    lead_s: float = Field(
        0.004,
        gt=0,
        le=0.5,
        description="how far ahead of the devices the plant computes [host s]; a generator"
        " change takes effect at most this late",
    )
    step_s: float = Field(0.001, gt=0, le=0.1, description="plant thread wake-up period [host s]")
    history_rate_hz: float = Field(
        5000.0,
        ge=500,
        le=100000,
        description="grid the plant stores states on; devices interpolate between (cubic"
        " Hermite in y and θ, whose derivatives are states) [Hz]",
    )
    truth_keep_s: float = Field(
        60.0, gt=0, description="ground truth kept for tests, the most recent [plant s]"
    )

    @field_validator("effects")
    @classmethod
    def _known_effects(cls, specs: tuple[str, ...]) -> tuple[str, ...]:
        from rig.identify.effects import parse_effect_spec  # the library loads the model

        for spec in specs:
            parse_effect_spec(spec)  # its ValueError names the effect and the parameter
        return specs


class EncoderTwinConfig(StrictModel):
    """The Arduino Uno reading the AEAT-6012 and the switching signal on A3."""

    protocol: EncoderProtocol = Field(
        "legacy-a7", description="legacy thesis sketch (table A.7) or the new binary firmware"
    )
    baud: int | None = Field(
        None, gt=0, description="Serial.begin rate [baud]; none: the protocol's (115200, 1000000)"
    )
    magnet_zero_counts: int = Field(
        0, ge=0, le=4095, description="AEAT 12-bit reading when the pendulum hangs (θ = 0)"
    )
    direction: Literal[1, -1] = Field(1, description="+1 if counts grow with θ, else -1")
    aeat_sample_rate_hz: float = Field(
        10420.0, gt=0, description="the AEAT's internal position update rate f_abs [Hz]"
    )
    loop_period_s: float = Field(
        1 / 370, gt=0, le=1, description="legacy sketch loop period on the board clock [s]"
    )
    loop_jitter_s: float = Field(
        20e-6, ge=0, description="standard deviation of the loop period (interrupts) [s]"
    )
    aeat_noise_lsb: float = Field(
        0.3, ge=0, description="AEAT reading noise, standard deviation [12-bit LSB]"
    )
    firmware_period_us: int = Field(
        500, ge=100, le=100000, description="the new firmware's slot period PERIOD_US [µs]"
    )
    clock_error_ppm: float = Field(
        0.0, ge=-10000, le=10000, description="board clock error; an Uno's resonator ±5000 [ppm]"
    )
    millis_at_start_s: float = Field(
        0.0, ge=0, description="the board's uptime at plant time 0 [s] (to reach wraps quickly)"
    )
    reset_boot_s: float = Field(
        1.0, ge=0, le=10, description="bootloader time after a reset before the sketch runs [s]"
    )
    reset_on_open: bool = Field(
        True, description="opening the port resets the board (the Uno's DTR auto-reset)"
    )
    a3_on_counts: int = Field(1023, ge=0, le=1023, description="A3 reading while the output is on")
    a3_noise_counts: float = Field(0.7, ge=0, description="A3 noise, standard deviation [counts]")
    check_host_baud: bool = Field(
        True, description="garble output while the host port's baud differs from the board's"
    )


class LaserTwinConfig(StrictModel):
    """The ILD1700 below the support, looking up at it."""

    measuring_range_mm: float = Field(20.0, gt=0, description="MR of the model (-20: 20 mm) [mm]")
    start_of_range_mm: float = Field(
        40.0, ge=0, description="SMR, distance from the sensor where the range starts [mm]"
    )
    rest_distance_mm: float = Field(
        50.0, ge=0, description="distance sensor to support at rest, y = 0 [mm] (mid-range)"
    )
    direction: Literal[1, -1] = Field(
        1, description="+1 if the distance grows as the support goes up (sensor below it)"
    )
    noise_um: float = Field(1.5, ge=0, description="measurement noise, standard deviation [µm]")
    speed_code: int = Field(0, ge=0, le=3, description="SET_SPEED at power-on: 0 = 2.5 kHz")
    ascii_output: bool = Field(False, description="ASCII_OUTPUT at power-on")
    output_type: int = Field(
        0, ge=0, le=2, description="SET_OUTPUTTYP at power-on: 0 current (factory), 2 RS422"
    )
    baud_code: int = Field(0, ge=0, le=3, description="SET_BAUDRATE at power-on: 0 = 115200")
    boot_s: float = Field(
        3.0, ge=0, le=20, description="power-on initialisation, deaf to commands (up to 10) [s]"
    )
    reply_delay_s: float = Field(
        0.003, ge=0, le=1, description="time from a command's last byte to its reply [s]"
    )
    interleave_replies: bool = Field(
        True,
        description="values keep streaming around a reply while DAT_OUT is on (UNCERTAIN for"
        " the 1700: newer models do)",
    )
    laser_off_code: int = Field(
        16378, ge=16370, le=16383, description="value sent while the laser is off (UNCERTAIN)"
    )
    clock_error_ppm: float = Field(0.0, ge=-1000, le=1000, description="sensor clock error [ppm]")
    serial_number: int = Field(1234568, ge=0, description="reported by GET_INFO")
    check_host_baud: bool = Field(
        True, description="garble output while the host port's baud differs from the sensor's"
    )


class AwgTwinConfig(StrictModel):
    """The Wavetek 75 behind a VISA TCPIP SOCKET resource."""

    host: Literal["127.0.0.1"] = Field("127.0.0.1", description="loopback only")
    port: int = Field(0, ge=0, le=65535, description="TCP port; 0 picks a free one")
    memory_points: int = Field(
        2048, ge=16, le=65536, description="waveform memory (2048 or 2096: UNCERTAIN)"
    )
    command_table: Path | None = Field(
        None,
        description="the driver's command-letter table TOML (configs/instruments/wavetek75.toml);"
        " none: the built-in defaults",
    )
    on_threshold: float = Field(
        500.0, description="point level at or above which the output switches the relay on"
    )
    point_rate_hz: float = Field(1000.0, gt=0, description="sample frequency at power-on [Hz]")
    max_point_rate_hz: float = Field(
        2.0e6, gt=0, description="highest sample frequency accepted (UNCERTAIN) [Hz]"
    )
    clock_error_ppm: float = Field(
        0.0, ge=-1000, le=1000, description="error of its sample clock: points run this fast [ppm]"
    )
    preload: WaveformSpec | None = Field(
        None,
        description="a waveform already in memory and running at power-on (as the generator"
        " keeps its last set-up), in rig.waveforms' spec format; none: output off",
    )
    termination: str = Field("\n", min_length=1, description="ends replies to queries")
    reply_delay_s: float = Field(0.001, ge=0, le=1, description="time to answer a query [s]")


class FaultBase(StrictModel):
    at_s: float = Field(ge=0, description="plant time the fault starts [s]")
    duration_s: float | None = Field(
        None, gt=0, description="how long it lasts [plant s]; none: to the end of the run"
    )

    @property
    def end_s(self) -> float:
        """Plant time the fault is over (infinite when it lasts to the end of the run)."""
        return self.at_s + (self.duration_s or math.inf)

    def in_force_during(self, since: float, until: float) -> bool:
        """Whether the fault is in force at some time in (since, until], or at `until` when
        the two are one. A fault starting at `until` is not: the bytes of (since, until] have
        arrived before it (the serial link delivers them in steps ending at fault edges)."""
        started = self.at_s < until or self.at_s <= since
        return started and self.end_s > since


class Unplug(FaultBase):
    """The cable is pulled: the port vanishes (a pty's reads fail, the generator's socket
    closes and refuses connections) and comes back after `duration_s`."""

    kind: Literal["unplug"] = "unplug"
    device: Device


class Garbage(FaultBase):
    """Random bytes inserted into a serial stream (electrical noise, a loose ground): glitches
    at random places, each `burst_bytes` long, never two in a row (a longer burst is one
    glitch with a larger `burst_bytes`)."""

    kind: Literal["garbage"] = "garbage"
    device: SerialDevice
    events_per_s: float = Field(200.0, gt=0, description="mean rate of glitches [1/s]")
    burst_bytes: int = Field(1, ge=1, le=256, description="random bytes per glitch")


class Drop(FaultBase):
    """Bytes lost from a serial stream (overruns): runs of `burst_bytes`, never two in a row."""

    kind: Literal["drop"] = "drop"
    device: SerialDevice
    probability: float = Field(
        0.01, gt=0, le=0.5, description="chance that a run of lost bytes starts at each byte"
    )
    burst_bytes: int = Field(1, ge=1, le=256, description="bytes lost per run")


class UsbLatency(FaultBase):
    """A USB serial bridge holding bytes back (FTDI latency timer): bytes leave when a packet
    is full or the timer expires, so the host gets bursts."""

    kind: Literal["usb_latency"] = "usb_latency"
    device: SerialDevice
    latency_timer_s: float = Field(0.016, gt=0, le=0.255, description="latency timer [s]")
    packet_bytes: int = Field(62, ge=1, le=4096, description="payload bytes per USB packet")


class Reset(FaultBase):
    """The device restarts: the Arduino's millis() returns to 0 after its bootloader, the
    laser reboots (info string, deaf while initialising, volatile settings restored)."""

    kind: Literal["reset"] = "reset"
    device: SerialDevice


class SensorError(FaultBase):
    """The laser reports an error code instead of values (no target, too close, ...)."""

    kind: Literal["sensor_error"] = "sensor_error"
    device: Literal["laser"] = "laser"
    code: int = Field(16370, ge=16370, le=16383, description="the error value sent")


class Silent(FaultBase):
    """The generator stops answering: it reads and executes nothing and replies to nothing,
    while its output keeps running."""

    kind: Literal["silent"] = "silent"
    device: Literal["awg"] = "awg"


Fault = Annotated[
    Unplug | Garbage | Drop | UsbLatency | Reset | SensorError | Silent,
    Field(discriminator="kind"),
]


class TwinsConfig(StrictModel):
    seed: int = Field(0, ge=0, description="seeds every noise and jitter source")
    speed: float = Field(1.0, gt=0, le=200, description="plant time per host time")
    plant: PlantConfig = PlantConfig()
    encoder: EncoderTwinConfig = EncoderTwinConfig()
    laser: LaserTwinConfig = LaserTwinConfig()
    awg: AwgTwinConfig = AwgTwinConfig()
    faults: tuple[Fault, ...] = Field((), description="faults injected at scripted times")


def load_twins_config(path: str | Path) -> TwinsConfig:
    """Load a twins TOML; relative file references are resolved from the file's folder."""
    path = Path(path)
    config = load_toml_config(path, TwinsConfig)
    base = path.resolve().parent
    plant, awg = config.plant, config.awg
    if plant.rig_config is not None and not plant.rig_config.is_absolute():
        plant = plant.model_copy(update={"rig_config": base / plant.rig_config})
    if awg.command_table is not None and not awg.command_table.is_absolute():
        awg = awg.model_copy(update={"command_table": base / awg.command_table})
    return config.model_copy(update={"plant": plant, "awg": awg})
