"""The independent rig itself: its mechanics conserve energy with the losses off, and its
files read back through the project's decoders as what was written."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drivers.encoder import LegacyLineDecoder
from drivers.ild1700 import BinaryValueDecoder
from tests.independent_rig import UNO, Physics, free_vibration, integrate


def test_energy_is_conserved_with_the_losses_off() -> None:
    p = Physics(damping_y=0.0, coulomb_y=0.0, damping_theta=0.0, coulomb_theta=0.0)
    path = integrate(p, 2.0, np.array([0.005, 0.0, 1.0, 3.0, 0.0]))
    y, yd, th, thd = path.state[:, 0], path.state[:, 1], path.state[:, 2], path.state[:, 3]
    a, b, phi = p.m1 * p.l1, p.m2 * p.l2, p.half_angle
    ds = a * np.sin(th + phi) + b * np.sin(th - phi)
    dc = a * np.cos(th + phi) + b * np.cos(th - phi)
    energy = (0.5 * p.total_mass * yd**2 + 0.5 * p.total_inertia * thd**2 + ds * yd * thd
              + 0.5 * p.stiffness * y**2 - 9.80665 * dc)
    kinetic = 0.5 * p.total_inertia * 3.0**2
    assert np.ptp(thd) > 1.0  # it moved
    assert np.ptp(energy) < 1e-9 * kinetic


def test_files_read_back_as_written(tmp_path: Path) -> None:
    capture = free_vibration(5, tmp_path, duration_s=4.0, with_arduino=True)
    samples = LegacyLineDecoder().feed(capture.arduino.read_bytes())
    assert samples.dropped <= 3 or capture.setup.board != UNO
    plant = capture.plant_time_of_arduino(samples.device_time_s)
    theta = capture.trajectory.theta(plant)
    reading = np.floor(capture.reading(theta)) % 1024
    assert np.mean(reading == samples.counts) > 0.95
    values = BinaryValueDecoder().feed(capture.laser.read_bytes())
    ok = values.digits < 16370
    assert ok.sum() > 0.8 * 4.0 * capture.setup.laser_rate_hz
    assert math.isclose(capture.rate_ppm, 1e6 * ((1 + 1e-6 * capture.setup.laser_ppm)
                                                 / (1 + 1e-6 * capture.setup.arduino_ppm) - 1))
