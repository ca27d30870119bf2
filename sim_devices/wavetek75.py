"""The Wavetek 75 twin behind a real VISA resource: a TCP server on 127.0.0.1 that pyvisa-py
opens as `TCPIP::127.0.0.1::<port>::SOCKET`.

The grammar is the one the found manual pages describe (docs/instruments.md §4): single action
letters (I Execute, Z Reset, J/H trigger, Y, G, XC, XH0/XH1), other commands one or two letters
plus a number (integer, float or exponential, non-programming characters between letter and
number ignored), quoted text to the display. Which letters set the point level, start address,
sample frequency and output comes from the driver's command table
(configs/instruments/wavetek75.toml, `drivers.wavetek75.config.CommandTable`), so twin and
driver share one guess, marked there.

Behaviour, where the pages are silent (UNCERTAIN, the twin's assumptions):
- `L` writes the point at the current address and advances it; the waveform is the points from
  the start address up to the highest address written since (a start address or Z).
- Every change is staged and takes effect at Execute (`I`); the display shows `*` until then.
- With output on, the relay follows the point levels (on at or above `on_threshold`), looped
  at the sample frequency from point 0 at the Execute that started it; Z turns the output off
  at once and restores the power-on settings (memory kept).
- A configured identity query is answered with one terminated line; no other command answers.
"""

from __future__ import annotations

import contextlib
import re
import select
import socket
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from drivers.wavetek75.config import CommandSpec, CommandTable, load_wavetek75_config
from rig.waveforms import SwitchingWaveform
from sim_devices.config import AwgTwinConfig
from sim_devices.faults import FaultSchedule
from sim_devices.plant import Plant

NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,2})?")
UNKNOWN_COMMAND = re.compile(r"[A-Za-z]+[ \t]*(?:" + NUMBER.pattern + ")?")
SEPARATORS = " \t\r\n,;"
# Commands of the found pages that the twin accepts without simulating them.
BUILT_IN_ACTIONS = ("G", "XC")
BUILT_IN_NUMBERED = ("XH", "XQ", "XT")
IDENTITY = "WAVETEK 75 (twin)"
RECEIVE_BUFFER_BYTES = 4096  # small, so a generator that stops reading soon stalls the talker


@dataclass(frozen=True)
class Role:
    """What a mnemonic does: `name` is the command table's field; `fixed` a number the
    command text carries itself (O1, O0), None for a number the host supplies."""

    name: str
    takes_number: bool
    fixed: float | None = None


def roles_from_table(table: CommandTable) -> dict[str, list[Role]]:
    """Mnemonic letters -> the roles they can play, from the driver's command table."""
    roles: dict[str, list[Role]] = {}
    for letters in BUILT_IN_NUMBERED:
        roles[letters] = [Role(f"built-in {letters}", True)]
    for letters in BUILT_IN_ACTIONS:
        roles[letters] = [Role(f"built-in {letters}", False)]
    for name in type(table).model_fields:
        spec = getattr(table, name)
        if not isinstance(spec, CommandSpec) or name == "display":
            continue
        head = spec.text.split("{", 1)[0]
        letters = re.match(r"[A-Za-z]*", head).group(0).upper()  # type: ignore[union-attr]
        if not letters:
            raise ValueError(f"command {name} ({spec.text!r}) does not start with letters")
        rest = head[len(letters) :].strip(SEPARATORS)
        if "{value" in spec.text:
            role = Role(name, True)
        elif rest:
            role = Role(name, True, float(rest))
        else:
            role = Role(name, False)
        roles.setdefault(letters, []).append(role)
    return roles


@dataclass(frozen=True)
class ParsedCommand:
    letters: str  # "" for display text
    number: float | None = None
    text: str | None = None


class CommandParser:
    """Splits the generator's input into commands; keeps an unfinished tail for the next
    read. Unknown letters and stray characters are collected in `errors` and skipped."""

    def __init__(self, mnemonics: dict[str, list[Role]]) -> None:
        self._mnemonics = sorted(mnemonics, key=len, reverse=True)
        self._numbered = {m for m, roles in mnemonics.items() if any(r.takes_number for r in roles)}
        self._buffer = ""
        self.errors: list[str] = []

    def feed(self, text: str, final: bool = False) -> list[ParsedCommand]:
        """Commands complete in the input so far. A trailing number may continue in the next
        read unless `final` (the message ended with its terminator)."""
        self._buffer += text
        commands: list[ParsedCommand] = []
        position = 0
        buffer = self._buffer
        while position < len(buffer):
            char = buffer[position]
            if char in SEPARATORS:
                position += 1
                continue
            if char in "\"'":
                end = buffer.find(char, position + 1)
                if end < 0:
                    break
                commands.append(ParsedCommand("", text=buffer[position + 1 : end]))
                position = end + 1
                continue
            upper = buffer[position : position + 3].upper()
            letters = next((m for m in self._mnemonics if upper.startswith(m)), None)
            if letters is None:
                # Skip the unknown command whole: its letters and the number after them.
                end = UNKNOWN_COMMAND.match(buffer, position)
                stop = end.end() if end is not None and end.end() > position else position + 1
                self.errors.append(f"unknown command {buffer[position:stop]!r}")
                position = stop
                continue
            after = position + len(letters)
            if letters not in self._numbered:
                commands.append(ParsedCommand(letters))
                position = after
                continue
            cursor = after
            while cursor < len(buffer) and buffer[cursor] in " \t":
                cursor += 1  # non-programming characters between letter and number
            match = NUMBER.match(buffer, cursor)
            if match is None or (match.end() == len(buffer) and not final):
                if cursor >= len(buffer) or match is not None:
                    break  # the number may still be arriving
                self.errors.append(f"{letters} without a number")
                position = after
                continue
            commands.append(ParsedCommand(letters, float(match.group(0))))
            position = match.end()
        self._buffer = buffer[position:]
        return commands


@dataclass(frozen=True)
class Settings:
    point_rate_hz: float
    output_on: bool = False
    start_address: int = 0


@dataclass
class GeneratorState:
    """The front panel and memory, for tests and `rig sim` to look at."""

    memory: np.ndarray
    address: int = 0
    high_water: int = 0  # one past the highest address written since the start address
    staged: Settings = field(default_factory=lambda: Settings(1000.0))
    active: Settings = field(default_factory=lambda: Settings(1000.0))
    active_levels: np.ndarray | None = None  # the waveform playing (0/1), set at Execute
    pending: bool = False  # a change waits for Execute (the display's asterisk)
    display: str = ""
    trigger_asserted: bool = False
    executes: list[float] = field(default_factory=list)  # plant times of Execute
    # (plant time the command was taken, output on): each change of the output, as it came
    output_changes: list[tuple[float, bool]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


class Wavetek75Twin:
    def __init__(self, config: AwgTwinConfig, plant: Plant, faults: FaultSchedule) -> None:
        self.config = config
        self.plant = plant
        self.faults = faults
        self.table = (
            load_wavetek75_config(config.command_table).commands
            if config.command_table is not None
            else CommandTable()
        )
        self._roles = roles_from_table(self.table)
        self._parser = CommandParser(self._roles)
        self.state = GeneratorState(memory=np.zeros(config.memory_points))
        self._power_on_state()
        if config.preload is not None:
            self._preload(config.preload.build())
        self._lock = threading.Lock()
        self._listener: socket.socket | None = None
        self._clients: list[socket.socket] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.port = 0
        self.error: BaseException | None = None
        self._served_until = -1.0  # plant time the fault schedule was checked up to
        self._listen()

    @property
    def listening(self) -> bool:
        """False while unplugged."""
        return self._listener is not None

    @property
    def connections(self) -> int:
        """Clients connected now (a guardian holds one for the whole session)."""
        return len(self._clients)

    def output_changes(self) -> list[tuple[float, bool]]:
        """Each change of the output: (plant time the command was taken, on)."""
        with self._lock:
            return list(self.state.output_changes)

    @property
    def resource(self) -> str:
        return f"TCPIP::127.0.0.1::{self.port}::SOCKET"

    def _power_on_state(self) -> None:
        power_on = Settings(self.config.point_rate_hz)
        self.state.staged = self.state.active = power_on
        self.state.address = self.state.high_water = 0
        self.state.pending = False
        self.state.active_levels = None

    def _preload(self, waveform: SwitchingWaveform) -> None:
        """Power on with `waveform` in memory, executed and output on at plant time 0."""
        state, points = self.state, waveform.n_points
        if points > len(state.memory):
            raise ValueError(f"preload: {points} points do not fit {len(state.memory)}")
        state.memory[:points] = waveform.levels * 1000.0
        state.address = state.high_water = points
        state.staged = state.active = Settings(waveform.point_rate, output_on=True)
        state.output_changes.append((0.0, True))
        state.active_levels = waveform.levels.copy()
        running = SwitchingWaveform(waveform.levels, self._true_rate(waveform.point_rate))
        state.executes.append(self.plant.set_drive(running, 0.0))

    def _true_rate(self, point_rate_hz: float) -> float:
        """The rate the points really play at, on the generator's own clock."""
        return point_rate_hz * (1 + self.config.clock_error_ppm * 1e-6)

    # ------------------------------------------------------------------ transport
    def _listen(self) -> None:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        listener.bind((self.config.host, self.port or self.config.port))
        listener.listen(4)
        self.port = listener.getsockname()[1]
        self._listener = listener

    def _hang_up(self) -> None:
        """Pull the cable: every connection is reset and nothing listens."""
        for client in self._clients:
            with contextlib.suppress(OSError):
                client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\0\0\0\0\0\0\0")
                client.close()
        self._clients.clear()
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="twin-awg", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._hang_up()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._serve_once(self.plant.clock.now())
        except BaseException as error:
            self.error = error
            raise

    def _serve_once(self, now: float) -> None:
        pulled = self.faults.starting("awg", "unplug", self._served_until, now)
        self._served_until = now
        if pulled and self._listener is not None:
            self._hang_up()  # even if already over: a starved thread must not miss it
        if self._listener is None and not self.faults.active("awg", now, "unplug"):
            self._listen()
        silent = bool(self.faults.active("awg", now, "silent"))
        sockets = [] if silent or self._listener is None else [self._listener, *self._clients]
        if not sockets:
            self._stop.wait(0.002)
            return
        readable, _, _ = select.select(sockets, [], [], 0.002)
        for ready in readable:
            if ready is self._listener:
                client, _ = ready.accept()
                self._clients.append(client)
                continue
            try:
                data = ready.recv(RECEIVE_BUFFER_BYTES)
            except OSError:
                data = b""
            if not data:
                self._clients.remove(ready)
                ready.close()
                continue
            text = data.decode("ascii", errors="replace")
            ended = text.endswith(("\n", "\r"))
            for command in self._parser.feed(text, final=ended):
                self._execute(command, self.plant.clock.now(), ready)
            self.state.errors.extend(self._parser.errors)
            self._parser.errors.clear()

    # ------------------------------------------------------------------ the instrument
    def _execute(self, command: ParsedCommand, now: float, client: socket.socket) -> None:
        state = self.state
        if not command.letters:
            state.display = command.text or ""
            return
        roles = self._roles[command.letters]
        role = next((r for r in roles if r.fixed is None or r.fixed == command.number), None)
        if role is None:
            state.errors.append(f"{command.letters}{command.number:g}: no such setting")
            return
        number = command.number
        with self._lock:
            match role.name:
                case "point":
                    self._write_point(float(number))  # type: ignore[arg-type]
                case "start_address":
                    self._set_start(int(number))  # type: ignore[arg-type]
                case "point_rate":
                    rate = float(number)  # type: ignore[arg-type]
                    if not 0 < rate <= self.config.max_point_rate_hz:
                        state.errors.append(f"sample frequency {rate:g} Hz out of range")
                        return
                    self._stage(replace(state.staged, point_rate_hz=rate))
                case "output_on" | "output_off":
                    self._stage(replace(state.staged, output_on=role.name == "output_on"))
                case "execute":
                    self._execute_staged(now)
                case "reset":
                    was_on = state.active.output_on
                    self._power_on_state()
                    self.plant.set_drive(None, now)
                    self._note_output(was_on, now)
                case "trigger_on" | "trigger_off":
                    state.trigger_asserted = role.name == "trigger_on"
                case "identify_query":
                    reply = (IDENTITY + self.config.termination).encode("ascii")
                    self._stop.wait(self.config.reply_delay_s)
                    with contextlib.suppress(OSError):
                        client.sendall(reply)
                case _:
                    pass  # accepted, not simulated (break points, return, counter, SRQ)

    def _stage(self, settings: Settings) -> None:
        self.state.staged = settings
        self.state.pending = True

    def _set_start(self, address: int) -> None:
        state = self.state
        if not 0 <= address < len(state.memory):
            state.errors.append(f"start address {address} outside 0..{len(state.memory) - 1}")
            return
        self._stage(replace(state.staged, start_address=address))
        state.address = state.high_water = address

    def _write_point(self, value: float) -> None:
        state = self.state
        if state.address >= len(state.memory):
            state.errors.append(f"point beyond memory ({len(state.memory)} points)")
            return
        state.memory[state.address] = value
        state.address += 1
        state.high_water = max(state.high_water, state.address)
        state.pending = True

    def _note_output(self, was_on: bool, now: float) -> None:
        if self.state.active.output_on != was_on:
            self.state.output_changes.append((now, self.state.active.output_on))

    def _execute_staged(self, now: float) -> None:
        state = self.state
        was_on = state.active.output_on
        state.active = state.staged
        state.pending = False
        start = state.active.start_address
        values = state.memory[start : max(state.high_water, start + 1)]
        levels = (values >= self.config.on_threshold).astype(np.uint8)
        state.active_levels = levels
        signal = SwitchingWaveform(levels, self._true_rate(state.active.point_rate_hz))
        effective = self.plant.set_drive(signal if state.active.output_on else None, now)
        state.executes.append(effective)
        self._note_output(was_on, now)

    def snapshot(self) -> GeneratorState:
        """A copy of the state, safe to read while the twin runs."""
        with self._lock:
            state = self.state
            return replace(
                state,
                memory=state.memory.copy(),
                executes=list(state.executes),
                output_changes=list(state.output_changes),
                errors=list(state.errors),
                active_levels=None if state.active_levels is None else state.active_levels.copy(),
            )
