"""Time bases of the twins: the plant's simulated time paced against the host's monotonic clock
(optionally faster than real time), and each device's own crystal or resonator, which runs a
little fast or slow."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlantClock:
    """Plant time [s] advances `speed` times as fast as the host's monotonic clock, from 0 at
    `start()`. Host times are kept in both `time.monotonic_ns` and `time.time_ns` epochs so tests
    can compare with whichever a driver stamps."""

    speed: float = 1.0
    _start_monotonic_ns: int = field(default=0, init=False)
    _start_epoch_ns: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"speed must be > 0 (got {self.speed})")

    @classmethod
    def started_at(cls, speed: float, monotonic_ns: int, epoch_ns: int) -> PlantClock:
        """A replica of a clock started elsewhere (another process: both epochs are the
        host's, shared by every process)."""
        clock = cls(speed)
        clock._start_monotonic_ns, clock._start_epoch_ns = monotonic_ns, epoch_ns
        return clock

    def start(self) -> None:
        self._start_monotonic_ns = time.monotonic_ns()
        self._start_epoch_ns = time.time_ns()

    @property
    def started(self) -> bool:
        return self._start_monotonic_ns != 0

    def now(self) -> float:
        """Current plant time [s]."""
        return (time.monotonic_ns() - self._start_monotonic_ns) * 1e-9 * self.speed

    def monotonic_ns_of(self, plant_time: float | np.ndarray) -> int | np.ndarray:
        """Host `time.monotonic_ns()` at which plant time(s) `plant_time` are (or were)
        reached: an int for a number, an int64 array for an array."""
        return self._host_ns(self._start_monotonic_ns, plant_time)

    def epoch_ns_of(self, plant_time: float | np.ndarray) -> int | np.ndarray:
        """Host `time.time_ns()` at which plant time(s) `plant_time` are (or were) reached."""
        return self._host_ns(self._start_epoch_ns, plant_time)

    def _host_ns(self, start_ns: int, plant_time: float | np.ndarray) -> int | np.ndarray:
        if isinstance(plant_time, np.ndarray):
            return start_ns + np.round(plant_time / self.speed * 1e9).astype(np.int64)
        return start_ns + round(plant_time / self.speed * 1e9)

    def wall_delay(self, plant_time: float) -> float:
        """Host seconds from now until plant time `plant_time` (negative if past)."""
        return (plant_time - self.now()) / self.speed


@dataclass(frozen=True)
class DeviceClock:
    """A device's own clock: it starts at 0 at plant time `boot_time` and runs
    (1 + error_ppm·1e-6) times as fast as plant time (a ceramic resonator may be off by 0.5 %)."""

    boot_time: float
    error_ppm: float = 0.0

    @property
    def rate(self) -> float:
        return 1.0 + self.error_ppm * 1e-6

    def device_time(self, plant_time: float) -> float:
        return (plant_time - self.boot_time) * self.rate

    def plant_time(self, device_time: float) -> float:
        return self.boot_time + device_time / self.rate
