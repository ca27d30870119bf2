"""A campaign as data (configs/campaign-*.toml): the session template (instruments, rig,
safety), the grid of switching frequencies × supply voltages, the subtended angle as the
operator set it, repeats and flicks per cell, the recording per run and the thermal budget.

Relative paths are taken from the campaign file's folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from rig.config.loading import StrictModel, load_toml_config
from rig.session.thermal import ThermalConfig
from rig.waveforms import SquareSpec


class GridConfig(StrictModel):
    """The cells: every frequency × every voltage, each a square wave at that frequency."""

    frequencies_hz: tuple[Annotated[float, Field(gt=0, le=1000)], ...] = Field(
        min_length=1, description="switching frequencies [Hz]"
    )
    voltages_v: tuple[Annotated[float, Field(gt=0, le=60)], ...] = Field(
        min_length=1, description="supply amplitudes [V] (set by hand or by the supply)"
    )
    duty: float = Field(0.5, gt=0, lt=1, description="share of each period that is on [1]")
    points_per_period: int = Field(
        6, ge=2, le=10_000, description="generator points per period (thesis: 6, 3 on 3 off)"
    )
    subtended_angle_deg: float | None = Field(
        None,
        gt=0,
        lt=180,
        description="2φ as the operator set the pendulums [deg]; none: the rig config's",
    )

    @model_validator(mode="after")
    def _distinct(self) -> GridConfig:
        for name in ("frequencies_hz", "voltages_v"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name}: a value is listed twice")
        return self

    def waveform(self, frequency: float) -> SquareSpec:
        return SquareSpec(
            frequency=frequency, duty=self.duty, points_per_period=self.points_per_period
        )


class FlickConfig(StrictModel):
    """How each run's flick is given: on the twins applied to the plant; on the rig the
    operator is prompted and the prompt's time recorded."""

    rad_s: tuple[float, ...] = Field(
        min_length=1,
        description="one run per flick and repeat: the θ̇ given [rad/s] (on the rig, what the "
        "operator is asked for: a nudge 5, a swing 15, just over the top 25, a firm spin 35)",
    )
    after_output_on_s: float = Field(
        0.0, ge=0, le=60, description="when, after output-on, the flick comes [session s]"
    )


class SupplyConfig(StrictModel):
    """Who sets the supply voltage: the operator at a variac (prompted, the answer recorded),
    or a programmable supply (on the twins, their supply twin)."""

    kind: Literal["variac", "programmable"] = Field(
        "variac", description="variac: prompted; programmable: set through the supply interface"
    )


class RecordingConfig(StrictModel):
    duration_s: float = Field(
        gt=0, le=3600, description="recording per run from output-on [session s]"
    )
    lead_in_s: float = Field(
        1.0, ge=0, le=60, description="recorded with the output off first [session s]"
    )


class CampaignConfig(StrictModel):
    """One campaign: the thesis's chapter-6 lab day, as data."""

    name: str = Field("campaign", min_length=1, description="a label for the campaign")
    operator: str = Field("", description="who runs it")
    notes: str = Field("", description="kept with every run")
    session: Path = Field(
        description="the session template (configs/session-*.toml): instruments, rig config, "
        "twins, safety; its waveform, duration, output and thermal budget are the campaign's"
    )
    grid: GridConfig
    repeats: int = Field(1, ge=1, le=100, description="runs per cell and flick [1]")
    flick: FlickConfig
    recording: RecordingConfig
    supply: SupplyConfig = SupplyConfig()
    thermal: ThermalConfig = Field(
        ThermalConfig(), description="the solenoid's budget; rests are planned between runs"
    )


def resolve(config: CampaignConfig, base: Path) -> CampaignConfig:
    """Relative paths taken from `base` (the campaign file's folder)."""

    def absolute(path: Path) -> Path:
        path = path.expanduser()
        return (path if path.is_absolute() else base / path).resolve()

    thermal = config.thermal.model_copy(update={"state_dir": absolute(config.thermal.state_dir)})
    return config.model_copy(update={"session": absolute(config.session), "thermal": thermal})


def load_campaign_config(path: str | Path) -> CampaignConfig:
    """Load a campaign TOML; errors name the file and each bad field."""
    path = Path(path)
    return resolve(load_toml_config(path, CampaignConfig), path.resolve().parent)
