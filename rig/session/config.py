"""A session as data (configs/session-*.toml): the instruments (serial ports, VISA resources,
or "twin" for the simulated rig started in-process), the rig config, the waveform, how long,
the operator's notes, where to record, the thermal budget and the safety timings.

Each instrument section is the driver's own config table (drivers' `EncoderConfig`,
`ILD1700Config`, `Wavetek75Config`) or the path of such a TOML file (configs/instruments/).
A port or resource of "twin" means the twins' one. Relative paths in the file are taken from
the file's folder, except `output`, which is taken from the working directory."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from drivers.encoder import EncoderConfig, load_encoder_config
from drivers.ild1700.config import ILD1700Config, load_ild1700_config
from drivers.wavetek75 import Wavetek75Config, load_wavetek75_config
from rig.config.loading import StrictModel, load_toml_config
from rig.session.thermal import ThermalConfig
from rig.waveforms import PointFileSpec, SequenceSpec, WaveformSpec
from sim_devices.config import TwinsConfig, load_twins_config

TWIN = "twin"


class LaserMountConfig(StrictModel):
    """How the laser looks at the support: y = direction · (reading − zero)."""

    zero_mm: float | None = Field(
        None,
        description="sensor reading with the support at rest [mm from the start of range]; "
        "none: the median reading before the output goes on (the support is at rest then)",
    )
    direction: Literal[1, -1] = Field(
        1, description="+1 if the reading grows as the support goes up (sensor below it)"
    )


class SafetyConfig(StrictModel):
    """Timings of the safety net (rig/session/README.md)."""

    heartbeat_interval_s: float = Field(
        0.2, gt=0, le=1, description="how often the runner tells the guardian it lives [s]"
    )
    heartbeat_timeout_s: float = Field(
        1.5,
        gt=0,
        le=10,
        description="silence after which the guardian switches the output off [s]",
    )
    stall_timeout_s: float = Field(
        2.0, gt=0, le=60, description="an instrument silent this long is stuck or lost [s]"
    )
    generator_probe_interval_s: float = Field(
        2.0,
        gt=0,
        le=60,
        description="how often the generator's connection is checked by writing its display [s]",
    )
    switching_margin_s: float = Field(
        1.0,
        ge=0,
        le=60,
        description="slack on the waveform's longest run when checking the relay signal follows "
        "it (on after output-on, still after output-off) [session s]",
    )
    off_retry_s: float = Field(
        30.0,
        gt=0,
        le=600,
        description="how long the runner and the guardian keep trying to switch off [s]",
    )
    reconnect_timeout_s: float = Field(
        20.0,
        gt=0,
        le=600,
        description="how long a serial instrument whose port vanished (a USB cable pulled) is"
        " waited for: its stable path is reopened when it comes back, the other streams go on"
        " recording meanwhile; after this the session stops on the fault [s]",
    )
    on_encoder_loss: Literal["output_off", "continue"] = Field(
        "output_off",
        description="what the output does while the encoder board is lost (its relay signal is"
        " the only check that the generator does what it is told): 'output_off' switches it"
        " off and back on when the board is back (the safe default); 'continue' leaves it on,"
        " unwatched, which the guardian's time limit still bounds",
    )
    flush_interval_s: float = Field(
        0.5,
        gt=0,
        le=1,
        description="recording flushed and fsynced this often: the most a SIGKILL loses [s]",
    )


class SyncConfig(StrictModel):
    """Delays from a sample to its message's last byte leaving the instrument, taken out by the
    clock sync so that streams with different delays line up (rig/session/delays.py)."""

    encoder_delay_s: float | None = Field(
        None,
        ge=0,
        le=0.1,
        description="from the encoder read to its message's last byte on the wire [s]; none: "
        "from the protocol (rigenc-v1 at 1 Mbaud: 0.29 ms; legacy-a7: about 1.9 ms)",
    )
    laser_delay_s: float | None = Field(
        None,
        ge=0,
        le=0.1,
        description="from the laser's measurement to its value's last byte on the wire [s]; "
        "none: one measuring cycle plus the value's bytes (0.57 ms at 2.5 kHz, binary, "
        "115200 baud; the cycle is UNCERTAIN)",
    )


class SessionConfig(StrictModel):
    """One lab session."""

    name: str = Field("session", min_length=1, description="a label for the recording")
    operator: str = Field("", description="who runs the session")
    notes: str = Field("", description="the operator's notes, kept in the recording")
    rig_config: Path | None = Field(
        None, description="the rig's parameters (configs/rig-*.toml, or the DIR/rig.toml "
        "rig identify wrote); kept with the recording"
    )
    duration_s: float = Field(
        gt=0, le=86_400, description="recording time from output-on [session s]"
    )
    lead_in_s: float = Field(
        1.0, ge=0, le=60, description="recording with the output off before it goes on [session s]"
    )
    output: Path = Field(
        Path("sessions/{start}-{name}.mcap"),
        description="the recording; {start} becomes the start time, {name} the name",
    )
    waveform: WaveformSpec = Field(description="the switching waveform (a rig.waveforms spec)")
    encoder: EncoderConfig | Path = Field(
        EncoderConfig(), description="encoder board: its config table or a TOML file"
    )
    laser: ILD1700Config | Path = Field(
        ILD1700Config(), description="ILD1700 laser: its config table or a TOML file"
    )
    generator: Wavetek75Config | Path = Field(
        Wavetek75Config(), description="Wavetek 75: its config table or a TOML file"
    )
    laser_mount: LaserMountConfig = LaserMountConfig()
    thermal: ThermalConfig = ThermalConfig()
    safety: SafetyConfig = SafetyConfig()
    sync: SyncConfig = SyncConfig()
    twins: TwinsConfig | Path | None = Field(
        None,
        description="the simulated rig used by instruments set to 'twin': a twins table or file",
    )
    time_scale: float | None = Field(
        None,
        gt=0,
        le=200,
        description="instrument time per host time, for twins of `rig sim --speed X` addressed "
        "by their ports; none: the in-process twins' speed, or 1 (real instruments)",
    )

    # -- resolved views (after `resolve_paths`) --------------------------------------------

    @property
    def encoder_config(self) -> EncoderConfig:
        assert isinstance(self.encoder, EncoderConfig), "call resolve_paths() first"
        return self.encoder

    @property
    def laser_config(self) -> ILD1700Config:
        assert isinstance(self.laser, ILD1700Config), "call resolve_paths() first"
        return self.laser

    @property
    def generator_config(self) -> Wavetek75Config:
        assert isinstance(self.generator, Wavetek75Config), "call resolve_paths() first"
        return self.generator

    @property
    def twins_config(self) -> TwinsConfig:
        assert isinstance(self.twins, TwinsConfig), "no twins (or call resolve_paths() first)"
        return self.twins

    @property
    def uses_twins(self) -> bool:
        return TWIN in (
            self.encoder_config.port,
            self.laser_config.port,
            self.generator_config.resource,
        )

    @property
    def speed(self) -> float:
        """Session time per host time: `time_scale`, the twins' speed, or 1."""
        if self.time_scale is not None:
            return self.time_scale
        return self.twins_config.speed if self.uses_twins else 1.0

    def output_path(self, start: datetime) -> Path:
        text = str(self.output).format(
            start=start.strftime("%Y%m%d-%H%M%S"), name=_safe_name(self.name)
        )
        return Path(text)


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name).strip("-") or "session"


def _resolve(path: Path, base: Path) -> Path:
    path = path.expanduser()
    return path if path.is_absolute() else base / path


def _resolve_waveform(spec: Any, base: Path) -> Any:
    if isinstance(spec, PointFileSpec):
        return spec.model_copy(update={"path": _resolve(spec.path, base)})
    if isinstance(spec, SequenceSpec):
        return spec.model_copy(update={"parts": [_resolve_waveform(p, base) for p in spec.parts]})
    return spec


def resolve_paths(config: SessionConfig, base: Path) -> SessionConfig:
    """Read the instrument and twins files a config names, and make its input paths absolute
    (relative ones are taken from `base`, the config file's folder)."""
    update: dict[str, Any] = {"waveform": _resolve_waveform(config.waveform, base)}
    if config.rig_config is not None:
        update["rig_config"] = _resolve(config.rig_config, base)
    loaders = {
        "encoder": load_encoder_config,
        "laser": load_ild1700_config,
        "generator": load_wavetek75_config,
    }
    for name, loader in loaders.items():
        value = getattr(config, name)
        if isinstance(value, Path):
            update[name] = loader(_resolve(value, base))
    resolved = config.model_copy(update=update)
    twins = config.twins
    if isinstance(twins, Path):
        twins = load_twins_config(_resolve(twins, base))
    if twins is None and resolved.uses_twins:
        twins = TwinsConfig()
    if twins is not None and twins.plant.rig_config is None and "rig_config" in update:
        # The simulated rig is the session's rig unless the twins name another.
        twins = twins.model_copy(
            update={"plant": twins.plant.model_copy(update={"rig_config": update["rig_config"]})}
        )
    return resolved.model_copy(update={"twins": twins})


def load_session_config(path: str | Path) -> SessionConfig:
    """Load a session TOML; errors name the file and each bad field."""
    path = Path(path)
    config = load_toml_config(path, SessionConfig)
    return resolve_paths(config, path.resolve().parent)
