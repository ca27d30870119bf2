"""Calibration of the rig's uncertain parameters against the thesis's regime tables: choose
circuit resistance, solenoid gap s0 and strength A, stop height and the pendulum's Coulomb
friction so the simulated maps reproduce tables 6.1 (25°) and 6.2 (45°). Table 6.3 (90°) is
never used in the fit: it is the held-out check, scored before and after.

The score is piecewise constant in the parameters (a regime set changes or not), so the search
is derivative-free and coarse: a Latin hypercube over the whole box, then a second, smaller
hypercube around the best point. Candidates of one round run as one sweep so that every core
stays busy. Run as `python -m rig.analysis.calibration` (see --help)."""

from __future__ import annotations

import argparse
import importlib
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc

from rig.analysis.sweep import SweepPlan, cells_of, plan_tasks, run_sweep
from rig.analysis.thesis_tables import THESIS_TABLES, score_map
from rig.config.rig import RigConfig, load_rig_config
from rig.config.writing import rig_config_toml

FIT_ANGLES = (25.0, 45.0)
HELD_OUT_ANGLE = 90.0


@dataclass(frozen=True)
class Dimension:
    path: str  # "section.field" in RigConfig
    low: float
    high: float
    log: bool  # search in log space (scale parameters)

    def value(self, unit: float) -> float:
        if self.log:
            return float(math.exp(math.log(self.low) + unit * math.log(self.high / self.low)))
        return float(self.low + unit * (self.high - self.low))

    def unit(self, value: float) -> float:
        if self.log:
            return math.log(value / self.low) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)


# Boxes around the defaults of configs/rig-*.toml (themselves the lead's first estimates).
SPACE = (
    Dimension("circuit.resistance", 0.25, 2.0, log=True),
    Dimension("solenoid.gap_at_rest", 0.02, 0.05, log=False),
    Dimension("solenoid.a", 1.0e-4, 8.0e-4, log=True),
    Dimension("stop.position", 0.01, 0.035, log=False),
    Dimension("friction.sigma_theta", 1.0e-5, 3.0e-4, log=True),
)

# The fit's own map: the thesis's grid, three flicks, 30 s per run (enough for the transient
# and 16+ steady periods at 1.5 Hz) to keep one round within minutes on two cores.
FIT_PLAN = SweepPlan(flicks_rad_s=(5.0, 20.0, 35.0), duration_s=30.0, sample_rate_hz=200.0)


def with_values(config: RigConfig, values: Mapping[str, float]) -> RigConfig:
    data = config.model_dump()
    for path, value in values.items():
        section, name = path.split(".")
        data[section][name] = value
    return RigConfig.model_validate(data)


def base_config(angle: float, directory: Path = Path("configs")) -> RigConfig:
    """configs/rig-{angle}deg.toml when present, else the thesis defaults at that angle."""
    path = directory / f"rig-{angle:g}deg.toml"
    if path.is_file():
        return load_rig_config(path)
    config = RigConfig()
    return with_values(config, {"pendulums.subtended_angle_deg": angle})


def score_configs(
    configs: Sequence[RigConfig], plan: SweepPlan, workers: int | None = None
) -> list[float]:
    """Each config's score against the thesis table of its angle, simulating only the cells
    that table filled; all configs in one sweep so every core stays busy."""
    per_config = []
    for config in configs:
        table = THESIS_TABLES[config.pendulums.subtended_angle_deg]
        per_config.append(plan_tasks([config], plan, only_cells=table.cells.keys()))
    outcomes = run_sweep([task for tasks in per_config for task in tasks], workers)
    results, start = [], 0
    for tasks in per_config:
        cells = cells_of(outcomes[start : start + len(tasks)])
        start += len(tasks)
        (score,) = score_map({(c.angle, c.frequency, c.voltage): c.regimes for c in cells})
        results.append(score.score)
    return results


@dataclass
class CalibrationResult:
    values: dict[str, float]
    fit_score: float  # mean over the fit tables
    fit_scores: dict[float, float]
    history: list[tuple[dict[str, float], float]]
    held_out_before: float
    held_out_after: float
    fit_before: dict[float, float]
    seconds: float


def _round_candidates(centre: np.ndarray | None, width: float, count: int, seed: int) -> np.ndarray:
    sampler = qmc.LatinHypercube(d=len(SPACE), seed=seed)
    unit = sampler.random(count)
    if centre is None:
        return unit
    return np.clip(centre + (unit - 0.5) * width, 0.0, 1.0)


def calibrate(
    rounds: Sequence[tuple[float, int]] = ((1.0, 24), (0.3, 12)),
    plan: SweepPlan = FIT_PLAN,
    workers: int | None = None,
    seed: int = 1,
    log: Any = print,
) -> CalibrationResult:
    """`rounds` of (box width in unit coordinates, candidates): the first spans the whole box,
    later ones are centred on the best so far. The defaults are included as a candidate."""
    started = time.monotonic()
    # Import the model here so every forked worker runs this one version of it.
    importlib.import_module("rig.model")
    importlib.import_module("rig.waveforms")
    bases = {angle: base_config(angle) for angle in (*FIT_ANGLES, HELD_OUT_ANGLE)}
    default_values = {d.path: _get(bases[FIT_ANGLES[0]], d.path) for d in SPACE}
    before = dict(zip(bases, score_configs(list(bases.values()), plan, workers), strict=True))
    fit_before = {a: before[a] for a in FIT_ANGLES}
    held_out_before = before[HELD_OUT_ANGLE]
    log(f"defaults: fit {fit_before}, held-out {held_out_before:.3f}")
    best_unit = np.array([min(1.0, max(0.0, d.unit(default_values[d.path]))) for d in SPACE])
    best_score = float(np.mean(list(fit_before.values())))
    best_scores = fit_before
    history: list[tuple[dict[str, float], float]] = [(default_values, best_score)]
    for round_index, (width, count) in enumerate(rounds):
        centre = None if round_index == 0 else best_unit
        candidates = _round_candidates(centre, width, count, seed + round_index)
        values = [
            {d.path: d.value(u) for d, u in zip(SPACE, row, strict=True)} for row in candidates
        ]
        configs = [with_values(bases[a], v) for v in values for a in FIT_ANGLES]
        scores = score_configs(configs, plan, workers)
        for i, candidate in enumerate(values):
            per_angle = {a: scores[len(FIT_ANGLES) * i + j] for j, a in enumerate(FIT_ANGLES)}
            mean = float(np.mean(list(per_angle.values())))
            history.append((candidate, mean))
            if mean > best_score:
                best_score, best_scores, best_unit = mean, per_angle, candidates[i]
        log(
            f"round {round_index + 1}: best fit score {best_score:.3f} "
            f"({time.monotonic() - started:.0f} s)"
        )
    best_values = {d.path: d.value(u) for d, u in zip(SPACE, best_unit, strict=True)}
    held_out = score_configs([with_values(bases[HELD_OUT_ANGLE], best_values)], plan, workers)
    return CalibrationResult(
        values=best_values,
        fit_score=best_score,
        fit_scores=best_scores,
        history=history,
        held_out_before=held_out_before,
        held_out_after=held_out[0],
        fit_before=fit_before,
        seconds=time.monotonic() - started,
    )


def _get(config: RigConfig, path: str) -> float:
    section, name = path.split(".")
    return float(getattr(getattr(config, section), name))


def write_calibrated_configs(result: CalibrationResult, directory: Path = Path("configs")) -> None:
    for angle in (*FIT_ANGLES, HELD_OUT_ANGLE):
        config = with_values(base_config(angle, directory), result.values)
        config = config.model_copy(update={"name": f"calibrated to tables 6.1/6.2, {angle:g}°"})
        header = (
            f"Rig at 2φ = {angle:g}° with the uncertain parameters calibrated to the thesis's\n"
            f"regime tables 6.1 (25°) and 6.2 (45°) by rig.analysis.calibration.\n"
            f"Fit score (mean Jaccard) {result.fit_score:.3f}; held-out table 6.3 (90°): "
            f"{result.held_out_before:.3f} before, {result.held_out_after:.3f} after."
        )
        path = directory / f"calibrated-{angle:g}deg.toml"
        path.write_text(rig_config_toml(config, header), encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=24, help="candidates over the whole box")
    parser.add_argument("--second", type=int, default=12, help="candidates around the best")
    parser.add_argument("--width", type=float, default=0.3, help="second box width [unit]")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--write", action="store_true", help="write configs/calibrated-*.toml")
    args = parser.parse_args()
    result = calibrate(((1.0, args.first), (args.width, args.second)), workers=args.workers)
    print(f"calibrated values: {result.values}")
    print(f"fit tables: before {result.fit_before} after {result.fit_scores}")
    print(
        f"held-out table 6.3: before {result.held_out_before:.3f} "
        f"after {result.held_out_after:.3f} ({result.seconds:.0f} s)"
    )
    if args.write:
        write_calibrated_configs(result)


if __name__ == "__main__":
    main()
