"""A second simulator of the rig, independent of `rig.model` and `rig.identify`, that writes
thesis-format captures with their truth (see README.md)."""

from tests.independent_rig.experiments import (
    Capture,
    Setup,
    draw_physics,
    draw_setup,
    driven,
    free_decay,
    free_vibration,
)
from tests.independent_rig.formats import EVERY_MS, UNO
from tests.independent_rig.physics import IDEAL, ZERO_CROSS, Physics, Trajectory, integrate

__all__ = [
    "EVERY_MS",
    "IDEAL",
    "UNO",
    "ZERO_CROSS",
    "Capture",
    "Physics",
    "Setup",
    "Trajectory",
    "draw_physics",
    "draw_setup",
    "driven",
    "free_decay",
    "free_vibration",
    "integrate",
]
