"""Legacy import on captures of the independent rig (`tests/independent_rig`): the offset's
error against its reported standard error over many seeds (both board kinds, ideal and
zero-crossing relays, a pendulum flicked in step with the 5 Hz forcing, dropouts, line
noise), and the time of one 40 s driven import. Run: `python -m benchmarks.legacy_import
[SEEDS] [--given-offset]` (default 20; `--given-offset`: the user gives the start
difference to within 20 ms, as `rig import legacy --offset` does). Targets: every offset
error within 3 σ and below 1 ms; the import of
a 40 s capture under 15 s."""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

from rig.identify.imports import LaserSettings, import_legacy
from rig.waveforms import read_point_file
from tests.independent_rig import driven

DURATION_S = 40.0


def main() -> None:
    numbers = [a for a in sys.argv[1:] if not a.startswith("--")]
    seeds = int(numbers[0]) if numbers else 20
    given = "--given-offset" in sys.argv
    rows, times, refused = [], [], 0
    print(f"{'seed':>4} {'board':>8} {'relay':>10} {'error ms':>9} {'σ ms':>7} {'err/σ':>6} "
          f"{'rate err ppm':>12} {'import s':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(seeds):
            capture = driven(seed, Path(folder) / str(seed), duration_s=DURATION_S)
            settings = LaserSettings(measuring_range_mm=capture.setup.measuring_range_mm)
            waveform = read_point_file(capture.waveform, capture.point_rate)
            # The laser time at which the terminal opened, give or take 20 ms.
            hint = float(capture.laser_time(capture.setup.arduino_open_s)) + 0.02 * (
                (seed % 5) / 2 - 1)
            start = time.perf_counter()
            try:
                _, _, alignment = import_legacy(capture.arduino, capture.laser, settings,
                                                waveform,
                                                offset_s=hint if given else None)
            except ValueError as error:
                refused += 1
                print(f"{seed:>4} refused: {error}")
                continue
            times.append(time.perf_counter() - start)
            assert alignment is not None
            error = alignment.offset_s - capture.offset_at(alignment.reference_time_s)
            sigma = alignment.offset_stderr_s
            rows.append((error, sigma))
            print(f"{seed:>4} {capture.setup.board:>8} {capture.notes['relay']:>10} "
                  f"{1e3 * error:9.3f} {1e3 * sigma:7.3f} {error / sigma:6.2f} "
                  f"{alignment.rate_ppm - capture.rate_ppm:12.1f} {times[-1]:8.2f}",
                  flush=True)
    worst_ratio = max((abs(e) / s for e, s in rows), default=math.nan)
    worst_ms = max((1e3 * abs(e) for e, _ in rows), default=math.nan)
    covered = sum(abs(e) <= 3 * s and abs(e) < 1e-3 for e, s in rows)
    print(f"seeds={seeds} aligned={len(rows)} refused={refused} within_3sigma_and_1ms={covered} "
          f"worst_error_ms={worst_ms:.3f} worst_error_over_sigma={worst_ratio:.2f} "
          f"import_40s_max_s={max(times, default=math.nan):.2f}")


if __name__ == "__main__":
    main()
