"""The Lyapunov estimator's spread over many Lorenz trajectories, the figures behind the
tolerances of tests/analysis/test_lyapunov.py: one trajectory is one draw, and its last
bits (hence which draw) differ from machine to machine. For each of N trajectories of 150 s
(x component, dt 0.01 s, the test's embedding) it prints the estimate and its reported
uncertainty, then their mean, spread, extremes and how often the truth lies outside 2 and
3 reported uncertainties. Run: `python -m benchmarks.lyapunov [N] [seed]` (default 48, 1).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from rig.analysis.lyapunov import largest_lyapunov
from tests.analysis.lorenz import LORENZ_EXPONENT, lorenz_x

DT = 0.01
DURATION_S = 150.0


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 48
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    started = time.perf_counter()
    exponents, uncertainties = [], []
    for k, x in enumerate(lorenz_x(count, DURATION_S, DT, seed=seed)):
        estimate = largest_lyapunov(x, dt=DT, dimension=5, delay=15, theiler=100, horizon=1200)
        if estimate.exponent is None or estimate.uncertainty is None:
            print(f"trajectory {k}: no exponent ({estimate.note})")
            continue
        exponents.append(estimate.exponent)
        uncertainties.append(estimate.uncertainty)
        print(f"trajectory {k}: {estimate.exponent:.4f} ± {estimate.uncertainty:.4f} /s")
    values, errors = np.array(exponents), np.array(uncertainties)
    z = np.abs(values - LORENZ_EXPONENT) / errors
    print(f"truth {LORENZ_EXPONENT} /s; {values.size} of {count} trajectories gave an exponent")
    print(f"mean {values.mean():.4f}, median {np.median(values):.4f}, standard deviation "
          f"{values.std(ddof=1):.4f}, range {values.min():.4f}..{values.max():.4f}")
    print(f"median reported uncertainty {np.median(errors):.4f}; median |error|/uncertainty "
          f"{np.median(z):.2f}; beyond 2: {np.mean(z > 2):.1%}, beyond 3: {np.mean(z > 3):.1%}")
    print(
        f"trajectories={values.size} mean={values.mean():.4f} std={values.std(ddof=1):.4f} "
        f"min={values.min():.4f} median_uncertainty={np.median(errors):.4f} "
        f"median_z={np.median(z):.2f} beyond_3={np.mean(z > 3):.3f} "
        f"seconds={time.perf_counter() - started:.0f}"
    )


if __name__ == "__main__":
    main()
