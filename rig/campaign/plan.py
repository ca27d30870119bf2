"""The campaign's runs and their order: voltage by voltage (the variac is set once per voltage),
frequency by frequency, then repeats × flicks; and the schedule the thermal budget makes of the
runs still to do (rests where the budget would run out), from which the time left is told."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rig.campaign.config import CampaignConfig

# Output-on time a run is charged beyond its recording [host s]: the wait for the relay to be
# seen off and the guardian's off, so a run never meets the budget's end mid-recording.
ON_MARGIN_S = 1.0


@dataclass(frozen=True)
class Run:
    index: int
    frequency_hz: float
    voltage_v: float
    flick_rad_s: float
    repeat: int  # 1-based

    @property
    def run_id(self) -> str:
        return (
            f"r{self.index:03d}-{self.frequency_hz:g}Hz-{self.voltage_v:g}V-"
            f"flick{self.flick_rad_s:g}-{self.repeat}"
        )

    @property
    def cell(self) -> tuple[float, float]:
        return (self.frequency_hz, self.voltage_v)


def plan_runs(config: CampaignConfig) -> list[Run]:
    grid = config.grid
    keys = [
        (frequency, voltage, flick, repeat)
        for voltage in grid.voltages_v
        for frequency in grid.frequencies_hz
        for repeat in range(1, config.repeats + 1)
        for flick in config.flick.rad_s
    ]
    return [Run(index, *key) for index, key in enumerate(keys, start=1)]


@dataclass(frozen=True)
class Step:
    """One step of the schedule: run `run`, after a rest of `rest_s` if the budget needs it."""

    run: Run
    rest_s: float  # rest needed before this run [host s]; 0 if none


def run_on_time_s(config: CampaignConfig, speed: float) -> float:
    """Output-on time one run is charged [host s]."""
    return config.recording.duration_s / speed + ON_MARGIN_S


def schedule(
    runs: Sequence[Run],
    config: CampaignConfig,
    speed: float,
    available_on_s: float,
    rest_remaining_s: float,
) -> list[Step]:
    """The rests the budget needs before each of `runs`, given what it allows now
    (`available_on_s` before a rest; `rest_remaining_s` of a rest under way, else the full rest
    once one is needed)."""
    thermal = config.thermal
    need = run_on_time_s(config, speed)
    if need > thermal.max_on_s:
        raise ValueError(
            f"one run needs {need:.1f} s of output-on time (recording "
            f"{config.recording.duration_s:g} s at speed {speed:g}, plus {ON_MARGIN_S:g} s), "
            f"more than the thermal budget's max_on_s = {thermal.max_on_s:g} s"
        )
    steps = []
    available = available_on_s
    for run in runs:
        rest = 0.0
        if need > available:
            rest = rest_remaining_s if rest_remaining_s > 0 else thermal.rest_s
            rest_remaining_s = 0.0
            available = thermal.max_on_s
        available -= need
        steps.append(Step(run, rest))
    return steps


def time_left_s(steps: Sequence[Step], per_run_s: float) -> tuple[float, float]:
    """(total, of which rests) [host s] for `steps` at `per_run_s` a run."""
    rests = sum(step.rest_s for step in steps)
    return rests + per_run_s * len(steps), rests
