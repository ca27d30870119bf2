"""A session in memory: the arrays that recording writes and reads back, and that analysis and
identification consume. Times are float seconds from `start_time_ns` (host epoch, ns), all on
the one synchronized clock; raw device times are kept beside them."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# Laser sample flags (`DisplacementStream.flags`): 0 is a good value, anything else is kept
# as a flagged sample and its displacement is NaN. Codes follow the ILD1700 error values.
LASER_OK = 0


@dataclass
class AngleStream:
    """Encoder samples: counts as read, and the unwrapped angle in radians."""

    time: np.ndarray  # [s] synchronized
    device_time: np.ndarray  # [s] the board's own clock, unwrapped
    counts: np.ndarray  # raw counts, 0 .. counts_per_rev-1
    angle: np.ndarray  # [rad] unwrapped, continuous across revolutions
    counts_per_rev: int = 1024


@dataclass
class SwitchingStream:
    """The relay's switching signal as sampled (0 off, 1 on)."""

    time: np.ndarray  # [s]
    level: np.ndarray  # 0/1


@dataclass
class DisplacementStream:
    """Laser samples: support displacement in metres, up positive, zero at rest."""

    time: np.ndarray  # [s] synchronized
    device_time: np.ndarray  # [s] reconstructed sensor time
    digits: np.ndarray  # raw 14-bit values as sent
    displacement: np.ndarray  # [m]; NaN where flags != LASER_OK
    flags: np.ndarray  # LASER_OK or the sensor's error code


@dataclass
class Event:
    time: float  # [s]
    kind: str  # "waveform_uploaded", "output_on", "output_off", "fault", "mark", ...
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass
class SessionData:
    # A session made here (simulated, imported) starts when it is made, on the host's epoch
    # clock like a recording: no file the tool writes has times from 1970.
    start_time_ns: int = field(default_factory=time.time_ns)
    angle: AngleStream | None = None
    switching: SwitchingStream | None = None
    displacement: DisplacementStream | None = None
    events: list[Event] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    # Simulated sessions also carry the model's true states (name -> array on `truth["t"]`).
    truth: dict[str, np.ndarray] | None = None

    @property
    def duration(self) -> float:
        ends = [
            s.time[-1]
            for s in (self.angle, self.switching, self.displacement)
            if s is not None and len(s.time)
        ]
        return float(max(ends)) if ends else 0.0


def from_simulation(
    result: Any, counts_per_rev: int = 1024, name: str = "simulation"
) -> SessionData:
    """A SessionData from a `rig.model.SimulationResult`: the ideal sensors (angle and
    displacement exactly as simulated, counts quantised as the encoder would), the relay as
    the switching signal, and every model state kept in `truth`."""
    t = np.asarray(result.t, dtype=float)
    theta = np.asarray(result.theta, dtype=float)
    counts = np.floor(np.mod(theta, 2 * np.pi) / (2 * np.pi) * counts_per_rev).astype(np.int64)
    no_digits = np.full(len(t), -1, dtype=np.int64)  # a simulation has no laser digits
    return SessionData(
        angle=AngleStream(t, t.copy(), counts, theta.copy(), counts_per_rev),
        switching=SwitchingStream(t.copy(), np.asarray(result.relay, dtype=np.uint8)),
        displacement=DisplacementStream(
            t.copy(),
            t.copy(),
            no_digits,
            np.asarray(result.y, dtype=float),
            np.zeros(len(t), dtype=np.int64),
        ),
        events=[Event(float(s), "impact") for s in np.asarray(result.impact_times)],
        metadata={"source": name},
        truth={
            "t": t,
            "y": np.asarray(result.y),
            "ydot": np.asarray(result.ydot),
            "theta": theta,
            "thetadot": np.asarray(result.thetadot),
            "current": np.asarray(result.current),
            "relay": np.asarray(result.relay),
        },
    )
