"""The Arduino Uno twin: an AEAT-6012 on the pendulum shaft and the generator's switching signal
on A3, streamed over a pty as the thesis sketch prints it (`legacy-a7`) or as the new firmware
frames it (`rigenc-v1`).

The board runs on its own clock (a resonator off by `clock_error_ppm`): the sketch's loop
period, `millis()` and `micros()` all follow it. The AEAT updates its position at f_abs
(10.42 kHz); a read returns the latest internal sample, quantised to 12 bits from an arbitrary
magnet zero, and the legacy sketch keeps only the top 10 of them. The board is USB powered,
so pulling the cable switches it off; replugging or resetting it restarts the sketch after
the bootloader, with millis() from 0, and so does opening the port (the Uno's DTR auto-reset)
unless `reset_on_open` is off. Neither sketch prints a banner."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim_devices.clock import DeviceClock
from sim_devices.config import EncoderTwinConfig
from sim_devices.faults import FaultSchedule
from sim_devices.legacy_sketch import TIMER0_OVERFLOW_S, legacy_line
from sim_devices.plant import Plant
from sim_devices.rigenc_frames import FRAME_LENGTH, rigenc_frames
from sim_devices.serial_link import BITS_PER_BYTE
from sim_devices.serial_twin import SerialTwin
from sim_devices.truth_log import TruthLog

PROTOCOL_BAUD = {"legacy-a7": 115200, "rigenc-v1": 1_000_000}
LEGACY_LONGEST_LINE = len("-59 -59 999 1023 1023\r\n ")

# When things happen within one pass of the legacy loop [board s after the pass starts]:
LEGACY_A3_SAMPLE = 14e-6  # analogRead samples 1.5 ADC clocks after it starts
LEGACY_AEAT_LATCH = 120e-6  # CSn falls after the 112 µs conversion
LEGACY_MILLIS_READS = (240e-6, 290e-6, 340e-6)  # millis() in mins(), secs(), tim()
LEGACY_PRINT = 240e-6  # the first character reaches the UART
LEGACY_SETUP_S = 200e-6  # setup() before the first pass

# The new firmware, per slot [board s after micros() is read]:
FIRMWARE_SETUP_S = 0.0602  # Serial.begin, delay(AEAT_POWER_UP_MS = 60)
FIRMWARE_AEAT_LATCH = 3e-6
FIRMWARE_A3_SAMPLE = 45e-6  # after the 12-bit read, analogRead's sample-and-hold
FIRMWARE_SEND = 150e-6  # after the 112 µs conversion
FIRMWARE_POLL_S = 8e-6  # loop() polls micros() this often: how late a slot is served


def aeat_counts12(
    theta: np.ndarray, magnet_zero: int, direction: int, noise_lsb: np.ndarray
) -> np.ndarray:
    """12-bit AEAT-6012 readings of shaft angles `theta` [rad]."""
    position = direction * theta / (2 * np.pi) * 4096 + magnet_zero + noise_lsb
    return np.floor(np.mod(position, 4096)).astype(np.int64) % 4096


def board_millis(board_time_s: np.ndarray) -> np.ndarray:
    """Vectorised `legacy_sketch.millis`."""
    overflows = np.floor(board_time_s / TIMER0_OVERFLOW_S).astype(np.int64)
    return (overflows + (3 * overflows) // 125) & 0xFFFFFFFF


def board_micros(board_time_s: np.ndarray) -> np.ndarray:
    """`micros()`: 4 µs steps on a 16 MHz board, wrapping at 2^32."""
    return (np.floor(board_time_s * 1e6 / 4).astype(np.int64) * 4) & 0xFFFFFFFF


class ArduinoTwin(SerialTwin):
    device = "encoder"

    def __init__(
        self,
        config: EncoderTwinConfig,
        port_path: Path,
        plant: Plant,
        faults: FaultSchedule,
        seed: int,
        step_s: float,
        truth_keep_s: float,
    ) -> None:
        baud = config.baud or PROTOCOL_BAUD[config.protocol]
        frame = LEGACY_LONGEST_LINE if config.protocol == "legacy-a7" else FRAME_LENGTH
        rate = (
            1 / config.loop_period_s
            if config.protocol == "legacy-a7"
            else (1e6 / config.firmware_period_us)
        )
        if frame * BITS_PER_BYTE * rate > baud:
            raise ValueError(
                f"encoder: {baud} baud cannot carry {frame}-byte samples at {rate:.0f}/s"
            )
        # One generator per random quantity, so each sample's draws do not depend on how the
        # samples were batched (the run is the same for a seed, whatever the thread timing).
        link_rng, self._timing_rng, self._poll_rng, self._aeat_rng, self._a3_rng = (
            np.random.default_rng([seed, 1, purpose]) for purpose in range(5)
        )
        super().__init__(port_path, baud, plant, faults, link_rng, config.check_host_baud, step_s)
        self.config = config
        self.truth = TruthLog(
            (
                "t_sample",
                "theta",
                "counts",
                "switching",
                "device_time_s",
                "board_time_s",
                "sequence",
            ),
            truth_keep_s,
            "t_sample",
        )
        self.boots: list[float] = []  # plant times the sketch started
        self._power_on(start=0.0, uptime=config.millis_at_start_s)

    # ------------------------------------------------------------------ power and resets
    def _power_on(self, start: float, uptime: float) -> None:
        """The sketch starts at plant time `start` with the board clock reading `uptime`."""
        config = self.config
        self._board: DeviceClock | None = DeviceClock(
            boot_time=start - uptime / (1 + config.clock_error_ppm * 1e-6),
            error_ppm=config.clock_error_ppm,
        )
        self.boots.append(start)
        self._sequence = 0
        if config.protocol == "legacy-a7":
            self._next_pass = uptime + LEGACY_SETUP_S
        else:
            period = config.firmware_period_us * 1e-6
            self._slot0 = FIRMWARE_SETUP_S
            self._sequence = max(0, math.ceil((uptime - self._slot0) / period))

    def on_reset(self, at: float) -> None:
        self._power_on(start=at + self.config.reset_boot_s, uptime=0.0)

    def on_host_open(self, at: float) -> None:
        if self.config.reset_on_open and self._board is not None:
            # The real board resets the instant the port opens, so nothing still in flight
            # here (sent before the twin noticed the open) may reach the host.
            self.link.discard()
            self.on_reset(at)

    def on_unplug(self, at: float) -> None:
        self._board = None  # USB powered: no cable, no board

    def on_replug(self, at: float) -> None:
        self._power_on(start=at + self.config.reset_boot_s, uptime=0.0)

    def on_input(self, data: bytes, now: float) -> None:
        """Both sketches ignore what the host sends."""

    # ------------------------------------------------------------------ measuring
    def produce(self, until: float) -> None:
        if self._board is None:
            return
        board_until = self._board.device_time(until)
        if self.config.protocol == "legacy-a7":
            self._produce_legacy(board_until)
        else:
            self._produce_firmware(board_until)

    def _read_encoder(self, latch_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True angles at, and 12-bit readings of, reads that latch at plant `latch_times`."""
        rate = self.config.aeat_sample_rate_hz
        internal = np.floor(latch_times * rate) / rate  # the AEAT's latest own sample
        theta, sensed = self.plant.measured("theta", internal)
        noise = self._aeat_rng.normal(0.0, self.config.aeat_noise_lsb, len(theta))
        return theta, aeat_counts12(
            sensed, self.config.magnet_zero_counts, self.config.direction, noise
        )

    def _read_a3(self, sample_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The generator output level at, and analogRead(A3) of, plant `sample_times`."""
        level = self.plant.command_at(sample_times)
        noise = self._a3_rng.normal(0.0, self.config.a3_noise_counts, len(level))
        reading = np.clip(np.round(level * float(self.config.a3_on_counts) + noise), 0, 1023)
        return level, reading.astype(np.int64)

    def _produce_legacy(self, board_until: float) -> None:
        config = self.config
        passes: list[float] = []
        while self._next_pass <= board_until:
            passes.append(self._next_pass)
            jitter = self._timing_rng.normal(0.0, config.loop_jitter_s)
            self._next_pass += max(config.loop_period_s + jitter, 0.5 * config.loop_period_s)
        if not passes:
            return
        board = self._board
        assert board is not None
        starts = np.array(passes)
        to_plant = board.plant_time
        latch = to_plant(starts + LEGACY_AEAT_LATCH)
        theta, counts12 = self._read_encoder(latch)
        level, a3 = self._read_a3(to_plant(starts + LEGACY_A3_SAMPLE))
        millis_reads = [board_millis(starts + offset) for offset in LEGACY_MILLIS_READS]
        counts10 = counts12 >> 2  # 10 clocks of a 12-bit part: D11..D2
        print_times = to_plant(starts + LEGACY_PRINT)
        for index in range(len(starts)):
            line = legacy_line(
                int(millis_reads[0][index]),
                int(millis_reads[1][index]),
                int(millis_reads[2][index]),
                int(counts10[index]),
                int(a3[index]),
            )
            self.link.send(line, float(print_times[index]))
        sequence = self._sequence + np.arange(len(starts))
        self._sequence += len(starts)
        self.truth.append(
            t_sample=latch,
            theta=theta,
            counts=counts10,
            switching=level,
            device_time_s=millis_reads[2] / 1000.0,
            board_time_s=starts + LEGACY_AEAT_LATCH,
            sequence=sequence,
        )

    def _produce_firmware(self, board_until: float) -> None:
        config = self.config
        period = config.firmware_period_us * 1e-6
        last = math.floor((board_until - self._slot0) / period)
        if last < self._sequence:
            return
        sequence = np.arange(self._sequence, last + 1)
        self._sequence = last + 1
        board = self._board
        assert board is not None
        lateness = self._poll_rng.uniform(0.0, FIRMWARE_POLL_S, len(sequence)) + np.abs(
            self._timing_rng.normal(0.0, config.loop_jitter_s, len(sequence))
        )
        reads = self._slot0 + sequence * period + lateness
        t_us = board_micros(reads)
        to_plant = board.plant_time
        latch = to_plant(reads + FIRMWARE_AEAT_LATCH)
        theta, counts12 = self._read_encoder(latch)
        level, a3 = self._read_a3(to_plant(reads + FIRMWARE_A3_SAMPLE))
        frames = rigenc_frames(sequence, t_us, counts12, a3 >= 512)
        self.link.send_many(frames, to_plant(reads + FIRMWARE_SEND))
        self.truth.append(
            t_sample=latch,
            theta=theta,
            counts=counts12,
            switching=level,
            device_time_s=t_us / 1e6,
            board_time_s=reads,
            sequence=sequence,
        )
