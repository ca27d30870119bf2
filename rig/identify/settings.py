"""Settings of an identification run (all have defaults; a TOML file may override them)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rig.config.loading import StrictModel


class WindowSettings(StrictModel):
    """Multiple shooting: each window is simulated from its own fitted initial state."""

    free_decay_s: float = Field(1.0, gt=0.05, le=60, description="window length, free decay [s]")
    free_vibration_s: float = Field(
        1.0, gt=0.05, le=60, description="window length, support free vibration [s]"
    )
    driven_s: float = Field(
        1.0, gt=0.05, le=60,
        description="window length, driven sessions [s]; windows start at relay closings so "
        "the current starts from 0 exactly",
    )
    min_windows: int = Field(
        9, ge=4, le=1000,
        description="free experiments: windows are shortened (to 0.1 s at least) until the "
        "free motion gives this many, fit and held out together",
    )
    initial_fit_span_s: float = Field(
        0.02, gt=0, le=1, description="half-span of the local fit giving a window's first "
        "guess of its initial state [s]",
    )


class IdentifySettings(StrictModel):
    windows: WindowSettings = WindowSettings()
    displacement_rate_hz: float = Field(
        500.0, gt=10, le=1e5, description="laser samples are block-averaged to about this rate"
    )
    holdout: Literal["auto", "interleaved", "last-session"] = Field(
        "auto",
        description="held-out windows: every `holdout_every`-th window of each session "
        "(`interleaved`, also what `auto` picks), or the last session whole (`last-session`, "
        "its sensor offsets then fitted with its windows' states)",
    )
    holdout_every: int = Field(3, ge=2, le=20, description="interleaved: every n-th window")
    screen_alpha: float = Field(
        0.05, gt=0, lt=1,
        description="a candidate is refitted only if its screening score test has a p-value "
        "below this (a filter for the refit budget; the held-out and BIC tests decide)",
    )
    heldout_alpha: float = Field(
        0.01, gt=0, lt=1,
        description="level of the one-sided paired test that the held-out error dropped",
    )
    refits_per_round: int = Field(2, ge=1, le=20, description="best candidates refitted")
    min_heldout_gain: float = Field(
        0.01, ge=0, lt=1,
        description="an effect is kept only if it removes at least this fraction of the "
        "held-out weighted squared error (real data always hold tiny systematics that are "
        "significant and useless)",
    )
    min_strength_sigmas: float = Field(
        2.0, ge=0, le=100,
        description="an effect is kept only if its fitted strength lies more than this many "
        "standard errors from its null (jointly over its strength parameters): an effect "
        "the fit cannot tell from zero is not found, whatever else it absorbed",
    )
    max_effects: int = Field(4, ge=0, le=20, description="effects added at most")
    generic_max_features: int = Field(
        3, ge=1, le=11, description="features of the generic dictionary turned on at most"
    )
    white_fraction: float = Field(
        0.05, gt=0, lt=1,
        description="a residual counts as white when a linear predictor from its own past "
        "explains less than this fraction of its variance",
    )
    settled_floor_ratio: float = Field(
        1.15, ge=1, le=10,
        description="the loop stops when every residual is white and its RMS is within this "
        "factor of the signal's noise floor (nothing is left for an effect to explain)",
    )
    max_iterations: int = Field(40, ge=1, le=500, description="Levenberg–Marquardt iterations")
    trial_iterations: int = Field(
        40, ge=1, le=500,
        description="iterations of a candidate's trial refit (the effect kept is then "
        "refitted with max_iterations); fewer is faster, but a refit stopped early can miss "
        "an effect that is there",
    )
    prediction_horizon_s: float = Field(
        0.25, gt=0, le=10,
        description="horizon of the short-horizon prediction error: each window's end state "
        "run on into the next stretch of data [s]",
    )
