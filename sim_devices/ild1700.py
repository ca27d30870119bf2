"""The ILD1700 twin: a laser triangulation sensor below the support, on an RS422/USB converter
(a pty). It measures at its measuring rate on its own clock, sends binary or ASCII values while
data output is on and the output type is digital, and answers the binary command protocol.

Settings the manual calls non-volatile (speed, format, output type, baud, averaging, limits)
survive a reboot; DAT_OUT_OFF and LASER_OFF do not. After power-on or RESET_BOOT the sensor is
deaf for `boot_s`, then sends its info text once, unframed (UNCERTAIN), and streams. Unplugging
the converter loses the bytes but the sensor keeps running on its own supply."""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import lfilter

from sim_devices.clock import DeviceClock
from sim_devices.config import LaserTwinConfig
from sim_devices.faults import FaultSchedule
from sim_devices.ild1700_protocol import (
    GET_INFO_DATA_BYTES,
    Command,
    CommandPacket,
    CommandParser,
    ReplyError,
    ValueCode,
    ascii_values,
    binary_values,
    distance_digits,
    error_reply_bytes,
    output_divider,
    reply_bytes,
)
from sim_devices.plant import Plant
from sim_devices.serial_twin import SerialTwin
from sim_devices.truth_log import TruthLog

BAUD_OF_CODE = (115200, 57600, 19200, 9600)
RATE_OF_CODE = (2500.0, 1250.0, 625.0, 312.5)
OUTPUT_TYPE_NAMES = ("current", "voltage", "RS422")
AVERAGE_TYPE_NAMES = ("recursive", "moving", "median")
AV_N = ((1, 4, 32, 128), (1, 4, 32, 128), (3, 5, 7, 9))  # SET_AV0..3 per averaging type
DIGITAL_OUTPUT = 2
MOVING_AVERAGE_MAX = 128
RECURSIVE_AVERAGE_MAX_EXPONENT = 15


@dataclass(frozen=True)
class Ild1700Settings:
    """What the sensor keeps in flash (SET_DEFAULT restores the factory values)."""

    speed_code: int = 0
    ascii_output: bool = False
    output_type: int = 0  # factory default: current output [1700 p.86]
    baud_code: int = 0
    average_type: int = 1  # moving
    average_n: int = 1
    average_index: int = 0  # the last SET_AV0..3
    error_output: int = 0
    error_handler: int = 0
    keylock: int = 0
    limits: tuple[int, ...] = (0, 0, 0, 0, 0)
    zero_offset_digits: int = 0


@dataclass
class _Reply:
    at: float  # plant time the reply starts to go out
    data: bytes
    then: Callable[[float], None] | None  # applied once the reply is queued
    received: float  # when the command arrived


class Ild1700Twin(SerialTwin):
    device = "laser"

    def __init__(
        self,
        config: LaserTwinConfig,
        port_path: Path,
        plant: Plant,
        faults: FaultSchedule,
        seed: int,
        step_s: float,
        truth_keep_s: float,
    ) -> None:
        link_rng, self._noise_rng = (np.random.default_rng([seed, 2, p]) for p in range(2))
        super().__init__(
            port_path,
            BAUD_OF_CODE[config.baud_code],
            plant,
            faults,
            link_rng,
            config.check_host_baud,
            step_s,
        )
        self.config = config
        self.settings = Ild1700Settings(
            speed_code=config.speed_code,
            ascii_output=config.ascii_output,
            output_type=config.output_type,
            baud_code=config.baud_code,
        )
        self.truth = TruthLog(
            ("t_sample", "y", "digits", "sent", "device_time_s"), truth_keep_s, "t_sample"
        )
        self.commands_seen: list[CommandPacket] = []
        self._parser = CommandParser()
        self._replies: deque[_Reply] = deque()
        self._quiet: list[tuple[float, float]] = []  # (from, to): values withheld (no interleave)
        self._boot(0.0)

    # ------------------------------------------------------------------ power
    def _boot(self, at: float) -> None:
        """Power-on or reboot at plant time `at`: volatile settings back on, deaf until ready."""
        self._clock = DeviceClock(boot_time=at, error_ppm=self.config.clock_error_ppm)
        self._ready_at = at + self.config.boot_s
        self._info_pending = True
        self.laser_on = True
        self.data_out = True
        self._replies.clear()
        self._parser.clear()
        self._average_state: np.ndarray = np.empty(0)
        self._set_rate_origin(self._clock.device_time(self._ready_at))

    def _set_rate_origin(self, sensor_time: float) -> None:
        """Measurements from `sensor_time` on, at the current measuring rate."""
        self._rate_origin = sensor_time
        self._next_index = 0

    def on_reset(self, at: float) -> None:
        self._boot(at)

    # ------------------------------------------------------------------ commands
    def on_input(self, data: bytes, now: float) -> None:
        if now < self._ready_at:
            return  # initialising: it neither executes nor answers
        for packet in self._parser.feed(data):
            self.commands_seen.append(packet)
            reply, then = self._execute(packet)
            previous = self._replies[-1].at if self._replies else now
            at = max(now, previous) + self.config.reply_delay_s
            self._replies.append(_Reply(at, reply, then, now))

    def _execute(self, packet: CommandPacket) -> tuple[bytes, Callable[[float], None] | None]:
        """The reply to `packet` and what happens once it is sent."""
        code, data = packet.code, packet.data
        try:
            command = Command(code)
        except ValueError:
            return error_reply_bytes(code, ReplyError.UNKNOWN_COMMAND), None
        takes_value = {
            Command.SET_AVX,
            Command.SET_AV_T,
            Command.SET_OUTPUTTYP,
            Command.SET_SPEED,
            Command.SET_BAUDRATE,
            Command.ASCII_OUTPUT,
            Command.SET_ERROROUTPUT,
            Command.SET_ERRORHANDLER,
            Command.SET_KEYLOCK,
            Command.SET_ZERO,
            Command.GET_MEASVALUE,
        }
        expected = 5 if command is Command.SET_LIMITS else int(command in takes_value)
        if len(data) != expected:
            return error_reply_bytes(code, ReplyError.INVALID_PARAMETER), None
        value = data[0] if data else 0
        ack = reply_bytes(code)
        s = self.settings

        def update(**changes: object) -> Callable[[float], None]:
            def apply(at: float) -> None:
                self._change_settings(replace(self.settings, **changes), at)  # type: ignore[arg-type]

            return apply

        def bad_value() -> tuple[bytes, None]:
            return error_reply_bytes(code, ReplyError.BAD_VALUE), None

        match command:
            case Command.GET_INFO:
                return reply_bytes(code, self.info_text()), None
            case Command.GET_SETTINGS:
                return reply_bytes(code, self._settings_words()), None
            case Command.DAT_OUT_ON | Command.DAT_OUT_OFF:
                on = command is Command.DAT_OUT_ON
                return ack, lambda at: setattr(self, "data_out", on)
            case Command.LASER_ON | Command.LASER_OFF:
                on = command is Command.LASER_ON
                return ack, lambda at: setattr(self, "laser_on", on)
            case Command.SET_SPEED:
                return (ack, update(speed_code=value)) if value <= 3 else bad_value()
            case Command.SET_BAUDRATE:
                return (ack, update(baud_code=value)) if value <= 3 else bad_value()
            case Command.ASCII_OUTPUT:
                return (ack, update(ascii_output=bool(value))) if value <= 1 else bad_value()
            case Command.SET_OUTPUTTYP:
                return (ack, update(output_type=value)) if value <= 2 else bad_value()
            case Command.SET_AV0 | Command.SET_AV1 | Command.SET_AV2 | Command.SET_AV3:
                index = command - Command.SET_AV0
                n = AV_N[s.average_type][index]
                return ack, update(average_index=index, average_n=n)
            case Command.SET_AVX:
                if s.average_type == 2:
                    return error_reply_bytes(code, ReplyError.FAILED), None
                if value > RECURSIVE_AVERAGE_MAX_EXPONENT or (
                    s.average_type == 1 and 2**value > MOVING_AVERAGE_MAX
                ):
                    return bad_value()
                return ack, update(average_n=2**value)
            case Command.SET_AV_T:
                if value > 2:
                    return bad_value()
                n = AV_N[value][s.average_index]
                return ack, update(average_type=value, average_n=n)
            case Command.SET_ERROROUTPUT:
                return (ack, update(error_output=value)) if value <= 3 else bad_value()
            case Command.SET_ERRORHANDLER:
                return (ack, update(error_handler=value)) if value <= 1 else bad_value()
            case Command.SET_KEYLOCK:
                return (ack, update(keylock=value)) if value <= 1 else bad_value()
            case Command.SET_LIMITS:
                return ack, update(limits=tuple(word & 0xFFFF for word in data))
            case Command.SET_UPPERLIMIT_F1 | Command.SET_LOWERLIMIT_F1:
                return ack, None  # the switching outputs are not simulated
            case Command.SET_ZERO:
                return self._set_zero(code, value)
            case Command.GET_MEASVALUE:
                return ack, None  # trigger mode is not simulated (UNCERTAIN reply form)
            case Command.SET_DEFAULT:
                return ack, self._factory_default
            case Command.RESET_BOOT:
                return ack, self._boot
        raise AssertionError(f"ILD1700 twin: {command.name} is known but not handled")

    def _set_zero(self, code: int, value: int) -> tuple[bytes, Callable[[float], None] | None]:
        if value > 1:
            return error_reply_bytes(code, ReplyError.BAD_VALUE), None
        if value == 0:
            return reply_bytes(code), lambda at: self._change_settings(
                replace(self.settings, zero_offset_digits=0), at
            )
        now = self.clock.now()
        digits = int(self._digits(np.array([now]), np.zeros(1), with_zero=False)[0])
        if digits >= ValueCode.NO_OBJECT:
            return error_reply_bytes(code, ReplyError.FAILED), None  # no target in range
        offset = 8184 - digits  # the current value becomes mid-range (MMR)
        return reply_bytes(code), lambda at: self._change_settings(
            replace(self.settings, zero_offset_digits=offset), at
        )

    def _factory_default(self, at: float) -> None:
        self.laser_on = self.data_out = True
        self._change_settings(Ild1700Settings(), at)

    def _change_settings(self, new: Ild1700Settings, at: float) -> None:
        old, self.settings = self.settings, new
        if new.baud_code != old.baud_code:
            self.link.baud = BAUD_OF_CODE[new.baud_code]  # after the reply, at the old rate
        if new.speed_code != old.speed_code:
            self._set_rate_origin(self._clock.device_time(at))
        if (new.average_type, new.average_n) != (old.average_type, old.average_n):
            self._average_state = np.empty(0)

    def info_text(self) -> bytes:
        """GET_INFO's 440 bytes: the manual's fields, one per CR LF line, padded with spaces
        (separators and padding UNCERTAIN)."""
        s, c = self.settings, self.config
        lines = (
            "ILD 1700 : Standard",
            f"output : {OUTPUT_TYPE_NAMES[s.output_type]}",
            f"frequency : {RATE_OF_CODE[s.speed_code]:g} Hz",
            f"average-number : {s.average_n}",
            "syncmode : M S off",
            f"keylock: {'yes' if s.keylock else 'no'}",
            f"range: {c.measuring_range_mm:g}",
            "option : 0",
            "date: 06/03/09",
            "sw type: 0",
            "Softwareversion : 5.005",
            f"speed : {s.speed_code}",
            f"average-type : {AVERAGE_TYPE_NAMES[s.average_type]}",
            f"hold value : {'yes' if s.error_handler else 'no'}",
            f"ASCII-output: {'yes' if s.ascii_output else 'no'}",
            "Flash enable: yes",
            f"serialnumber: {c.serial_number}",
            "articlenumber : 4120088",
            "bootloaderversion: 1.52",
        )
        text = "\r\n".join(lines).encode("ascii")
        return text.ljust(GET_INFO_DATA_BYTES, b" ")[:GET_INFO_DATA_BYTES]

    def _settings_words(self) -> bytes:
        """GET_SETTINGS data: the fields in the order the manual lists them (p.68), one word
        each. The real word order and length are UNCERTAIN (pages missing)."""
        s = self.settings
        exponent = max(0, s.average_n.bit_length() - 1)
        upper, lower, upper_h, lower_h, master = s.limits
        words = (
            exponent,
            upper,
            lower,
            upper_h,
            lower_h,
            master,
            0,
            s.error_handler,
            0,
            0,
            s.average_type,
            s.baud_code,
            int(s.ascii_output),
            int(self.laser_on),
            0,
            s.output_type,
            s.speed_code,
            0,
        )
        return struct.pack(f">{len(words)}I", *words)

    # ------------------------------------------------------------------ measuring
    @property
    def measuring_rate_hz(self) -> float:
        return RATE_OF_CODE[self.settings.speed_code]

    def produce(self, until: float) -> None:
        while True:
            boundary = self._replies[0].at if self._replies else until
            self._measure(min(boundary, until))
            if not self._replies or self._replies[0].at > until:
                return
            reply = self._replies.popleft()
            self.link.send(reply.data, reply.at)
            if not self.config.interleave_replies:
                self._quiet.append((reply.received, self.link.busy_until))
            if reply.then is not None:
                reply.then(self.link.busy_until)

    def _measure(self, until: float) -> None:
        if until < self._ready_at:
            return
        if self._info_pending:
            self._info_pending = False
            self.link.send(self.info_text(), self._ready_at)
        rate = self.measuring_rate_hz
        last = int(np.floor((self._clock.device_time(until) - self._rate_origin) * rate))
        if last < self._next_index:
            return
        index = np.arange(self._next_index, last + 1)
        self._next_index = last + 1
        sensor_times = self._rate_origin + index / rate
        times = self._clock.plant_time(sensor_times)
        y, sensed = self.plant.measured("y", times)
        digits = self._digits(times, sensed, with_zero=True)
        divider = output_divider(rate, self.link.baud, self.settings.ascii_output)
        send_at = times + 1.0 / rate  # a value leaves one cycle after its exposure
        sent = (
            (index % divider == 0)
            & self.data_out
            & (self.settings.output_type == DIGITAL_OUTPUT)
            & ~self._withheld(send_at)
        )
        if sent.any():
            encode = ascii_values if self.settings.ascii_output else binary_values
            self.link.send_many(encode(digits[sent]), send_at[sent])
        self.truth.append(t_sample=times, y=y, digits=digits, sent=sent, device_time_s=sensor_times)

    def _withheld(self, times: np.ndarray) -> np.ndarray:
        """Values that a reply holds back when the sensor does not interleave."""
        self._quiet = [(a, b) for a, b in self._quiet if b >= times[0]]
        out = np.zeros(len(times), dtype=bool)
        for start, end in self._quiet:
            out |= (times >= start) & (times <= end)
        return out

    def _digits(self, times: np.ndarray, y: np.ndarray, with_zero: bool) -> np.ndarray:
        """What the sensor reports for support displacements `y` [m] at plant `times`."""
        c = self.config
        distance = c.rest_distance_mm + c.direction * y * 1000.0
        distance = distance + self._noise_rng.normal(0.0, c.noise_um * 1e-3, len(y))
        x = distance - c.start_of_range_mm
        if with_zero:
            x = self._average(x)
        digits = distance_digits(x, c.measuring_range_mm)
        if with_zero and self.settings.zero_offset_digits:
            valid = digits < ValueCode.NO_OBJECT
            shifted = np.clip(digits + self.settings.zero_offset_digits, 0, 16368)
            digits = np.where(valid, shifted, digits)
        if not self.laser_on:
            digits[:] = c.laser_off_code
        for fault in self.faults.all():
            if fault.kind == "sensor_error" and fault.device == self.device:
                end = fault.at_s + (fault.duration_s or np.inf)
                digits = np.where((times >= fault.at_s) & (times < end), fault.code, digits)
        return digits

    def _average(self, x: np.ndarray) -> np.ndarray:
        """The sensor's averaging (recursive, moving or median over N), carried across calls."""
        n = self.settings.average_n
        if n <= 1:
            return x
        if self.settings.average_type == 0:
            state = self._average_state if len(self._average_state) else np.array([x[0]])
            alpha = 1.0 / n
            out, _ = lfilter([alpha], [1.0, alpha - 1.0], x, zi=state * (1 - alpha))
            self._average_state = np.array([out[-1]])
            return out
        history = self._average_state if len(self._average_state) else np.full(n - 1, x[0])
        window = np.concatenate([history, x])
        self._average_state = window[-(n - 1) :]
        if self.settings.average_type == 1:
            return np.convolve(window, np.ones(n) / n, mode="valid")
        return np.median(sliding_window_view(window, n), axis=1)
