"""Regime maps: simulate the rig over switching frequency × supply voltage × subtended angle,
several flicks per cell (coexisting attractors depend on the initial flick), classify each
run, and keep per cell the set of regimes found. Runs go to local processes by default
(concurrent.futures) or to an existing Dask distributed scheduler."""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field

from rig.analysis.regimes import THESIS_LABELS, UNCLASSIFIED
from rig.analysis.settings import AnalysisSettings
from rig.config.loading import StrictModel
from rig.config.rig import RigConfig

THESIS_FREQUENCIES = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0)
THESIS_VOLTAGES = (14.0, 18.0, 22.0)


class SweepPlan(StrictModel):
    """What one map simulates; the rig (and its subtended angle) comes with each config."""

    frequencies_hz: tuple[float, ...] = Field(
        THESIS_FREQUENCIES, min_length=1, description="switching frequencies [Hz]"
    )
    voltages_v: tuple[float, ...] = Field(
        THESIS_VOLTAGES, min_length=1, description="supply amplitudes [V]"
    )
    flicks_rad_s: tuple[float, ...] = Field(
        (5.0, 15.0, 25.0, 35.0),
        min_length=1,
        description="initial θ̇ given by hand, one run each [rad/s]: a nudge, a swing, just "
        "over the top, a firm spin",
    )
    duration_s: float = Field(40.0, gt=0, description="simulated time per run [s]")
    sample_rate_hz: float = Field(250.0, gt=0, description="output samples per second [Hz]")
    duty: float = Field(0.5, gt=0, lt=1, description="square-wave duty [1]")


@dataclass(frozen=True)
class RunTask:
    rig: dict[str, Any]  # RigConfig.model_dump(), plain data for any worker
    frequency: float
    voltage: float
    flick: float
    duration: float
    sample_rate: float
    duty: float
    settings: dict[str, Any]

    @property
    def angle(self) -> float:
        return float(self.rig["pendulums"]["subtended_angle_deg"])


@dataclass(frozen=True)
class RunOutcome:
    angle: float
    frequency: float
    voltage: float
    flick: float
    label: str
    kind: str
    reason: str

    @property
    def cell(self) -> tuple[float, float, float]:
        return (self.angle, self.frequency, self.voltage)


def run_task(task: RunTask) -> RunOutcome:
    """Simulate one flick in one cell and classify it (module-level: picklable for workers)."""
    from rig.analysis.forcing import forcing_from_frequency
    from rig.analysis.regimes import classify
    from rig.analysis.series import series_from_arrays
    from rig.identify.effects.configured import rig_model
    from rig.model import simulate
    from rig.waveforms import square

    model = rig_model(RigConfig.model_validate(task.rig), supply_voltage=task.voltage)
    waveform = square(task.frequency, duty=task.duty)
    result = simulate(
        model, waveform, task.duration, sample_rate=task.sample_rate, flick=task.flick
    )
    settings = AnalysisSettings.model_validate(task.settings)
    series = series_from_arrays(result.t, result.theta, thetadot=result.thetadot, settings=settings)
    verdict = classify(series, forcing_from_frequency(task.frequency), settings)
    return RunOutcome(
        task.angle,
        task.frequency,
        task.voltage,
        task.flick,
        verdict.label,
        verdict.kind,
        verdict.reason,
    )


def plan_tasks(
    rigs: Sequence[RigConfig],
    plan: SweepPlan,
    settings: AnalysisSettings | None = None,
    only_cells: Collection[tuple[float, float]] | None = None,
) -> list[RunTask]:
    """Every rig × frequency × voltage × flick, or only the (frequency, voltage) cells given."""
    settings_data = (settings or AnalysisSettings()).model_dump()
    return [
        RunTask(
            rig.model_dump(),
            f,
            v,
            flick,
            plan.duration_s,
            plan.sample_rate_hz,
            plan.duty,
            settings_data,
        )
        for rig in rigs
        for f in plan.frequencies_hz
        for v in plan.voltages_v
        if only_cells is None or (f, v) in only_cells
        for flick in plan.flicks_rad_s
    ]


def _local_runs(tasks: Sequence[RunTask], workers: int) -> Iterator[tuple[int, RunOutcome]]:
    if workers <= 1:
        yield from enumerate(map(run_task, tasks))
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_task, task): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            yield futures[future], future.result()


def _dask_runs(tasks: Sequence[RunTask], scheduler: str) -> Iterator[tuple[int, RunOutcome]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as error:
        raise RuntimeError(
            "--scheduler needs Dask distributed: pip install 'rig[distributed]'"
        ) from error
    with Client(scheduler) as client:
        futures = client.map(run_task, tasks, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        for future in dask_completed(futures):
            yield index[future.key], future.result()


def run_sweep(
    tasks: Sequence[RunTask],
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[RunOutcome], None] | None = None,
) -> list[RunOutcome]:
    """All tasks' outcomes, in the order of `tasks`. `scheduler` (tcp://host:port) sends them
    to Dask; otherwise `workers` local processes (default: every core)."""
    if scheduler:
        runs = _dask_runs(tasks, scheduler)
    else:
        runs = _local_runs(tasks, workers or os.cpu_count() or 1)
    outcomes: list[RunOutcome | None] = [None] * len(tasks)
    for index, outcome in runs:
        outcomes[index] = outcome
        if progress is not None:
            progress(outcome)
    return [outcome for outcome in outcomes if outcome is not None]


def _label_order(label: str) -> tuple[int, str]:
    return (THESIS_LABELS.index(label) if label in THESIS_LABELS else len(THESIS_LABELS), label)


@dataclass(frozen=True)
class MapCell:
    angle: float
    frequency: float
    voltage: float
    regimes: frozenset[str]  # classified labels found over the flicks
    runs: tuple[RunOutcome, ...]

    @property
    def regimes_text(self) -> str:
        return "/".join(sorted(self.regimes, key=_label_order))


def cells_of(outcomes: Iterable[RunOutcome]) -> list[MapCell]:
    """Group runs by cell; unclassified runs are kept but add no regime to the set."""
    grouped: dict[tuple[float, float, float], list[RunOutcome]] = {}
    for outcome in outcomes:
        grouped.setdefault(outcome.cell, []).append(outcome)
    return [
        MapCell(*key, frozenset(o.label for o in runs if o.label != UNCLASSIFIED), tuple(runs))
        for key, runs in sorted(grouped.items())
    ]


CSV_COLUMNS = (
    "subtended_angle_deg",
    "frequency_hz",
    "voltage_v",
    "regimes",
    "runs",
    "unclassified",
    "per_flick",
)


def write_map_csv(cells: Sequence[MapCell], path: Path) -> None:
    """One row per cell: the regime set ("/"-joined, thesis legend order) and every flick's
    outcome as flick=label (unclassified runs as flick=unclassified:kind)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for cell in cells:
            per_flick = ";".join(
                f"{run.flick:g}="
                + (run.label if run.label != UNCLASSIFIED else f"{UNCLASSIFIED}:{run.kind}")
                for run in cell.runs
            )
            unclassified = sum(run.label == UNCLASSIFIED for run in cell.runs)
            writer.writerow(
                [
                    f"{cell.angle:g}",
                    f"{cell.frequency:g}",
                    f"{cell.voltage:g}",
                    cell.regimes_text,
                    len(cell.runs),
                    unclassified,
                    per_flick,
                ]
            )


def read_map_csv(path: Path) -> dict[tuple[float, float, float], frozenset[str]]:
    """{(angle, frequency, voltage): regimes} from a map CSV written by `write_map_csv`."""
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    if rows and set(CSV_COLUMNS) - set(rows[0]):
        raise ValueError(f"{path}: not a regime-map CSV (columns {sorted(rows[0])})")
    return {
        (
            float(r["subtended_angle_deg"]),
            float(r["frequency_hz"]),
            float(r["voltage_v"]),
        ): frozenset(filter(None, r["regimes"].split("/")))
        for r in rows
    }
