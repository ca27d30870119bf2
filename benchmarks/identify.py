"""Identification benchmark: how long `rig identify` takes on the two cases the issue names.

- driven: 60 s of driven data with one effect the fit is not told about (the iron's magnetic
  saturation, κ = 0.0045 1/A²), as in tests/identify/test_driven.py: the coupled rig under
  random relay intervals, recorded at two supply voltages (5 and 7 V, 30 s each: the
  saturation is told from the pull's V² only across voltages);
- free decay: 20 s of a pendulum released at 135° with the support clamped, an eccentric
  encoder magnet undeclared, as in tests/identify/test_free_decay.py.

The sessions are simulated and measured first (not timed); each identification is timed
from the sessions in memory to the result (wall and CPU seconds). `--profile` prints where
the driven identification spends its time (cProfile, top entries by cumulative time).

    python -m benchmarks.identify [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from rig.identify import LIBRARY, Identification, IdentifySettings, identify
from tests.identify.sessions import (
    FREE_DECAY_START,
    config_with,
    driven_sessions,
    driven_start,
    driven_truth,
    free_decay_initial,
    free_decay_truth,
    measured,
)

DRIVEN_VOLTS, DRIVEN_EACH_S = (5.0, 7.0), 30.0
DRIVEN_EFFECT, DRIVEN_VALUES = "magnetic_saturation", {"saturation": 0.0045}
DECAY_S = 20.0
DECAY_EFFECT, DECAY_VALUES = "encoder_eccentricity", {"sine": 0.004, "cosine": -0.006}
DRIVEN_TARGET_S, DECAY_TARGET_S = 60.0, 5.0
PROFILE_ENTRIES = 25

T = TypeVar("T")


def timed(action: Callable[[], T]) -> tuple[float, float, T]:
    """(wall seconds, CPU seconds of this process, result)."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = action()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def report(
    label: str, wall: float, cpu: float, target: float, result: Identification, expected: str
) -> None:
    found = [added.effect.name for added in result.after.effects]
    verdict = "as expected" if found == [expected] else f"EXPECTED [{expected}]"
    print(
        f"{label}: {wall:.1f} s wall, {cpu:.1f} s CPU (target {target:g} s); "
        f"effects found {found} ({verdict}); {len(result.study.windows)} windows, "
        f"{result.study.evaluator.simulations} window simulations"
    )
    free = {when: getattr(result, when).errors["heldout"]["free_run"]
            for when in ("before", "after")}
    figures = ", ".join(f"{k} {free['before'][k]:.3g} → {v:.3g}" for k, v in free["after"].items()
                        if k.endswith(("_rms_rad", "_rms_m")) and k in free["before"])
    print(f"  held-out free run: {figures} over {free['after']['horizon_s']:.3g} s of "
          f"{free['after']['span_s']:.3g} s")


def driven_case(directory: Path) -> Callable[[], Identification]:
    truth = LIBRARY[DRIVEN_EFFECT].apply(driven_truth(), DRIVEN_VALUES)
    sessions = driven_sessions(truth, DRIVEN_VOLTS, DRIVEN_EACH_S, directory, seed=51)
    named = [(name, data) for name, data, _ in sessions]
    settings = IdentifySettings(holdout="interleaved")
    return lambda: identify(named, "driven", driven_start(), settings)


def decay_case(directory: Path) -> Callable[[], Identification]:
    truth = LIBRARY[DECAY_EFFECT].apply(free_decay_truth(config_with()), DECAY_VALUES)
    data = measured(
        truth, DECAY_S, directory / "decay.mcap", seed=11, initial=free_decay_initial(truth)
    )
    return lambda: identify([("decay", data)], "free-decay", config_with(friction=FREE_DECAY_START))


def profiled(action: Callable[[], T]) -> tuple[float, float, T]:
    profile = cProfile.Profile()
    wall, cpu, result = timed(lambda: profile.runcall(action))
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("cumulative").print_stats(PROFILE_ENTRIES)
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(PROFILE_ENTRIES)
    print(text.getvalue())
    return wall, cpu, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--profile", action="store_true", help="profile the driven identification (cProfile)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        directory = Path(folder)
        decay = decay_case(directory)
        driven = driven_case(directory)
        decay_wall, decay_cpu, decay_result = timed(decay)
        report(
            f"free decay, {DECAY_S:g} s",
            decay_wall,
            decay_cpu,
            DECAY_TARGET_S,
            decay_result,
            DECAY_EFFECT,
        )
        runner = profiled if args.profile else timed
        driven_wall, driven_cpu, driven_result = runner(driven)
        report(
            f"driven, {len(DRIVEN_VOLTS)} × {DRIVEN_EACH_S:g} s",
            driven_wall,
            driven_cpu,
            DRIVEN_TARGET_S,
            driven_result,
            DRIVEN_EFFECT,
        )
    print(f"driven_s={driven_wall:.1f} free_decay_s={decay_wall:.1f}")


if __name__ == "__main__":
    main()
