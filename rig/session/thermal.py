"""The solenoid's thermal budget (thesis 4.2.2): after `max_on_s` of heating the solenoid must
rest `rest_s` with the output off before it may heat again. Without the capacitor the circuit
overheats and wires burnt when this was ignored, so the runner refuses sessions that would
break the budget and pauses or stops when it runs out.

What counts as heating is configurable and always stated: `output_on` counts every second the
generator's output is on (the thesis's rule, conservative), `relay_on` counts the seconds the
relay conducts, estimated as output-on time × the waveform's duty (fraction of on points).
Only a complete rest resets the count; a partial rest earns nothing (conservative).

The state persists as JSON in a state directory so that back-to-back sessions are counted. A
lock file held for the whole session (released by the kernel even on SIGKILL) keeps two
sessions from driving the same solenoid at once."""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from enum import StrEnum
from pathlib import Path
from typing import IO, Literal

import numpy as np
from pydantic import Field

from rig.config.loading import StrictModel

STATE_VERSION = 1


class HeatingCount(StrEnum):
    OUTPUT_ON = "output_on"
    RELAY_ON = "relay_on"


class ThermalConfig(StrictModel):
    """Thermal budget of the solenoid and SSR (defaults: thesis 4.2.2, 15 min on, 10 min rest)."""

    max_on_s: float = Field(
        900.0, gt=0, le=86_400, description="heating allowed before a rest is required [s]"
    )
    rest_s: float = Field(
        600.0, ge=0, le=86_400, description="rest with the output off that resets the count [s]"
    )
    counting: HeatingCount = Field(
        HeatingCount.OUTPUT_ON,
        description="what counts as heating: output_on (output-on time) or relay_on "
        "(output-on time × waveform duty)",
    )
    on_exhausted: Literal["pause", "stop"] = Field(
        "pause",
        description="when the budget runs out mid-session: pause (rest, then resume) or stop",
    )
    state_dir: Path = Field(
        Path("~/.local/state/rig"), description="directory of the persisted budget state (JSON)"
    )
    crash_margin_s: float = Field(
        3.0,
        ge=0,
        le=60,
        description="heating added when a session died without saving its end: the guardian's "
        "off time plus the save interval [s]",
    )


class ThermalBudgetError(RuntimeError):
    """A session or waveform that would break the thermal budget (the message says why)."""


class SessionLockedError(RuntimeError):
    """Another session holds the solenoid."""


@dataclass
class ThermalState:
    """What is persisted: the heating counted since the last full rest, and the output state."""

    heated_s: float = 0.0  # heating counted since the last full rest [s]
    output_on: bool = False  # True while a session has the output on (True on load = crash)
    off_since_unix: float | None = None  # when the output last went off [unix s]
    updated_unix: float = 0.0  # when this state was last written [unix s]


def longest_on_run_s(levels: np.ndarray, point_rate: float) -> float:
    """Longest stretch the cyclically repeated points hold the relay on [s]; inf if always on."""
    on = np.asarray(levels) != 0
    if on.all():
        return math.inf
    if not on.any():
        return 0.0
    # Rotate so the sequence starts on an off point: runs then never wrap around the cycle.
    start = int(np.argmin(on))
    rolled = np.concatenate([on[start:], on[:start], [False]]).astype(np.int8)
    changes = np.diff(rolled)
    run_starts = np.flatnonzero(changes == 1)
    run_ends = np.flatnonzero(changes == -1)
    return float((run_ends - run_starts).max()) / point_rate


class ThermalBudget:
    """Counts heating and rest against the budget; `clock` returns unix seconds."""

    def __init__(
        self,
        config: ThermalConfig,
        label: str,
        duty: float,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not 0.0 <= duty <= 1.0:
            raise ValueError(f"waveform duty must be within 0..1, got {duty}")
        self.config = config
        self.clock = clock
        self.directory = config.state_dir.expanduser()
        self.state_file = self.directory / f"thermal-{label}.json"
        self.lock_file = self.directory / f"thermal-{label}.lock"
        # Heating per second of output-on time.
        self.heating_rate = 1.0 if config.counting is HeatingCount.OUTPUT_ON else duty
        self.load_warning: str | None = None
        self.state = self._load()
        self._on_since: float | None = None

    # -- persistence -----------------------------------------------------------------------

    def _load(self) -> ThermalState:
        if not self.state_file.is_file():
            return ThermalState(off_since_unix=None, updated_unix=self.clock())
        try:
            raw = json.loads(self.state_file.read_text(encoding="utf-8"))
            if raw.get("version") != STATE_VERSION:
                raise ValueError(f"unknown version {raw.get('version')!r}")
            state = ThermalState(
                heated_s=float(raw["heated_s"]),
                output_on=bool(raw["output_on"]),
                off_since_unix=None
                if raw["off_since_unix"] is None
                else float(raw["off_since_unix"]),
                updated_unix=float(raw["updated_unix"]),
            )
        except (ValueError, KeyError, TypeError) as error:
            # An unreadable state must not grant a fresh budget: assume it is spent.
            state = ThermalState(
                heated_s=self.config.max_on_s,
                off_since_unix=self.clock(),
                updated_unix=self.clock(),
            )
            self.load_warning = f"{self.state_file}: unreadable ({error}); assuming budget spent"
            return state
        if state.output_on:
            # The last session died with the output on; the guardian switched it off soon after.
            margin = self.config.crash_margin_s
            state.heated_s += margin * self.heating_rate
            state.output_on = False
            state.off_since_unix = state.updated_unix + margin
        return state

    def save(self) -> None:
        """Write the state atomically (rename), counting heating up to now."""
        now = self.clock()
        self._accumulate(now)
        self.state.updated_unix = now
        self.directory.mkdir(parents=True, exist_ok=True)
        payload = {"version": STATE_VERSION, "counting": self.config.counting.value}
        payload.update(asdict(self.state))
        temporary = self.state_file.with_suffix(".json.tmp")
        temporary.write_text(json.dumps(payload, indent=1), encoding="utf-8")
        os.replace(temporary, self.state_file)

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the solenoid for one session; a second session on it fails at once."""
        self.directory.mkdir(parents=True, exist_ok=True)
        handle: IO[str] = self.lock_file.open("a+", encoding="utf-8")
        try:
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip() or "unknown"
                raise SessionLockedError(
                    f"another session is using this solenoid (pid {holder}, lock {self.lock_file})"
                ) from None
            handle.seek(0)
            handle.truncate()
            handle.write(str(os.getpid()))
            handle.flush()
            yield
        finally:
            handle.close()

    # -- accounting ------------------------------------------------------------------------

    def _accumulate(self, now: float) -> None:
        if self._on_since is not None:
            self.state.heated_s += (now - self._on_since) * self.heating_rate
            self._on_since = now

    def _apply_completed_rest(self, now: float) -> None:
        off_since = self.state.off_since_unix
        if (
            self._on_since is None
            and off_since is not None
            and now - off_since >= self.config.rest_s
        ):
            self.state.heated_s = 0.0

    def heated_s(self) -> float:
        """Heating counted since the last full rest [s], up to now."""
        now = self.clock()
        self._accumulate(now)
        self._apply_completed_rest(now)
        return self.state.heated_s

    def available_on_s(self) -> float:
        """Output-on time left before a rest is needed [s] (inf if nothing heats)."""
        left = max(0.0, self.config.max_on_s - self.heated_s())
        return math.inf if self.heating_rate == 0 else left / self.heating_rate

    def rest_remaining_s(self) -> float:
        """Rest still needed before the count resets [s]; 0 while on or already rested."""
        now = self.clock()
        if self._on_since is not None or self.heated_s() == 0.0:
            return 0.0
        off_since = self.state.off_since_unix
        return (
            self.config.rest_s
            if off_since is None
            else max(0.0, self.config.rest_s - (now - off_since))
        )

    @property
    def is_on(self) -> bool:
        return self._on_since is not None

    def output_on(self) -> None:
        if self._on_since is None:
            self._on_since = self.clock()
            self.state.output_on = True
            self.save()

    def output_off(self) -> None:
        if self._on_since is not None:
            now = self.clock()
            self._accumulate(now)
            self._on_since = None
            self.state.output_on = False
            self.state.off_since_unix = now
            self.save()

    # -- checks ----------------------------------------------------------------------------

    def describe(self) -> str:
        config = self.config
        what = "output-on time" if config.counting is HeatingCount.OUTPUT_ON else "relay on-time"
        return (
            f"{_seconds(config.max_on_s)} on, then {_seconds(config.rest_s)} rest, counting {what}"
        )

    def check_waveform(self, levels: np.ndarray, point_rate: float) -> None:
        """Refuse a waveform whose single on-stretch is longer than the whole budget."""
        longest = longest_on_run_s(levels, point_rate)
        if longest > self.config.max_on_s:
            shown = (
                "the relay on for ever"
                if math.isinf(longest)
                else f"the relay on for {longest:.1f} s"
            )
            raise ThermalBudgetError(
                f"the waveform holds {shown} at a stretch, longer than the thermal budget "
                f"({self.describe()})"
            )

    def check_session(self, output_on_s: float) -> None:
        """Refuse a session of `output_on_s` of output-on time that the budget cannot allow."""
        rest_left = self.rest_remaining_s()
        available = self.available_on_s()
        if available <= 0.0:
            raise ThermalBudgetError(
                f"the thermal budget is spent: the solenoid must rest {_seconds(rest_left)} more "
                f"before a session ({self.describe()}; state {self.state_file})"
            )
        if output_on_s > available and self.config.on_exhausted == "stop":
            raise ThermalBudgetError(
                f"the session needs {_seconds(output_on_s)} of output-on time but the thermal "
                f"budget allows {_seconds(available)} now ({self.describe()}); shorten it, wait "
                f"{_seconds(self.config.rest_s)} with the output off, or set "
                "on_exhausted = 'pause'"
            )


def _seconds(value: float) -> str:
    """A duration for messages: whole seconds when long, tenths when a budget is short."""
    return f"{value:.0f} s" if value >= 10.0 else f"{value:.2g} s"
