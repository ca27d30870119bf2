"""Shared by the driver-on-twin tests: test-friendly twin configs, reading a driver for a while,
and checking what a driver returned against the twins' ground truth."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sim_devices.config import EncoderTwinConfig, LaserTwinConfig, TwinsConfig
from sim_devices.twin_rig import TwinRig

# Faster than real time keeps the tests short; every time in a twin config is plant time.
SPEED = 4.0


def fast_config(
    encoder: dict[str, Any] | None = None, laser: dict[str, Any] | None = None, **top: Any
) -> TwinsConfig:
    encoder_config = {"magnet_zero_counts": 1234, "reset_boot_s": 0.3, **(encoder or {})}
    laser_config = {"boot_s": 0.3, **(laser or {})}
    return TwinsConfig(
        speed=top.pop("speed", SPEED),
        encoder=EncoderTwinConfig(**encoder_config),
        laser=LaserTwinConfig(**laser_config),
        **top,
    )


def read_for(
    rig: TwinRig, read: Callable[[float], Any], plant_seconds: float, twin: Any = None
) -> list[Any]:
    """Call a driver's `read` until the plant clock has moved `plant_seconds` on. With `twin`
    (a serial twin), also until the driver has caught up with everything that twin sent
    until then, however loaded the machine."""
    batches = []
    end = rig.now() + plant_seconds
    while rig.now() < end:
        batches.append(read(0.02))
        rig.check()
    if twin is not None:
        wait_for(lambda: twin.processed >= end)
        while True:  # until what waited in the port's queue has been read too
            delivered = twin.port.queued_bytes == 0
            batches.append(read(0.05))
            if delivered:
                return batches
    return batches


def concat(batches: list[Any], name: str) -> np.ndarray:
    return np.concatenate([getattr(batch, name) for batch in batches])


def host_ns(rig: TwinRig, plant_times: np.ndarray) -> np.ndarray:
    """Host monotonic ns at which plant times were reached."""
    return np.asarray(rig.clock.monotonic_ns_of(np.asarray(plant_times, dtype=float)))


def found_in_window(
    got_host_ns: np.ndarray,
    got_keys: np.ndarray,
    truth_host_ns: np.ndarray,
    truth_keys: np.ndarray,
    window_s: float,
) -> np.ndarray:
    """For each returned sample: does a true sample with the same key (a row of values) exist
    that happened at most `window_s` (host time) before the sample was read, and not after?"""
    order = np.argsort(truth_host_ns)
    truth_host_ns, truth_keys = truth_host_ns[order], truth_keys[order]
    lo = np.searchsorted(truth_host_ns, got_host_ns - int(window_s * 1e9), side="left")
    hi = np.searchsorted(truth_host_ns, got_host_ns, side="right")
    return np.array(
        [
            bool(np.any(np.all(truth_keys[a:b] == key, axis=1)))
            for a, b, key in zip(lo, hi, got_keys, strict=True)
        ],
        dtype=bool,
    )


def found(got_keys: np.ndarray, truth_keys: np.ndarray) -> np.ndarray:
    """For each returned sample (a row of values): is it exactly one of the true samples?"""
    truth = {tuple(row) for row in truth_keys.tolist()}
    return np.array([tuple(row) in truth for row in got_keys.tolist()], dtype=bool)


def warm_up_decoders() -> None:
    """Compile the drivers' numba decoders before a test times anything: a cold compile takes
    seconds, during which a twin's stream would overflow the pty."""
    from drivers.encoder import EncoderConfig, make_decoder
    from sim_devices.legacy_sketch import legacy_line
    from sim_devices.rigenc_frames import rigenc_frames

    config = EncoderConfig()
    lines = b"".join(legacy_line(m, m, m, 5, 0) for m in range(0, 30, 3))
    make_decoder("legacy-a7", config).feed(lines)
    frames = rigenc_frames(np.arange(8), np.arange(8) * 500, np.full(8, 7), np.zeros(8, bool))
    make_decoder("rigenc-v1", config).feed(frames.tobytes())


def wait_for(condition: Callable[[], object], timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.005)
