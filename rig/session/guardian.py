"""The output guardian: a separate process that switches the generator's output off when the
runner dies or hangs, so the solenoid is never left on, even after SIGKILL of the runner.

The runner starts it before output-on. It opens its OWN connection to the generator and then
watches its stdin, a pipe whose only writer is the runner:
- end of file means the runner has died (the kernel closes the pipe even on SIGKILL): output
  off at once;
- no heartbeat for `heartbeat_timeout_s` while the output is on (from `on` to `off`) means the
  runner hangs (or was stopped): output off;
- output on longer than the runner announced (`on <seconds>`): output off (a second line of
  defence for the thermal budget).
Commands from the runner, one per line: `beat`, `on <max_on_wall_s>`, `off` (switch off now,
answers `off`), `bye` (switch off and exit). The guardian answers `ready <identity>` once
connected and `tripped <reason>` whenever it switched off on its own. It runs in its own
session so a Ctrl-C on the terminal reaches only the runner, which then shuts down properly.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from drivers.interfaces import WaveformGenerator
from rig.session.output import set_output


class GuardianError(RuntimeError):
    """The guardian could not be started or did not confirm a command."""


@dataclass(frozen=True)
class GuardianSettings:
    heartbeat_timeout_s: float
    off_retry_s: float  # how long to keep trying (reconnecting) before giving up, loudly
    log_file: Path


def _log(log_file: Path, message: str) -> None:
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    line = f"{stamp} guardian[{os.getpid()}]: {message}"
    try:
        with log_file.open("a", encoding="utf-8") as handle:
            handle.write(line + "\n")
    except OSError:
        pass
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


class _Watch:
    """The guardian's side: its own generator connection and the rules that switch it off."""

    def __init__(
        self,
        open_generator: Callable[[], WaveformGenerator],
        settings: GuardianSettings,
        reply: Callable[[str], None],
    ) -> None:
        self.open_generator = open_generator
        self.settings = settings
        self.reply = reply
        self.generator = open_generator()
        self.generator.open()
        self.identity = self.generator.identify()
        self.on_deadline: float | None = None

    def switch_off(self, reason: str) -> bool:
        """Output off through this connection, reconnecting if it fails; True when done."""
        self.on_deadline = None
        give_up = time.monotonic() + self.settings.off_retry_s
        attempt = 0
        while True:
            attempt += 1
            try:
                set_output(self.generator, False)
                _log(self.settings.log_file, f"output off ({reason}, attempt {attempt})")
                return True
            except Exception as error:  # any failure: reconnect and try again
                _log(self.settings.log_file, f"output off failed ({error!r}); reconnecting")
                if time.monotonic() > give_up:
                    _log(
                        self.settings.log_file,
                        "COULD NOT SWITCH THE OUTPUT OFF: switch the generator off by hand",
                    )
                    return False
                time.sleep(0.2)
                with contextlib.suppress(Exception):  # the old connection is broken anyway
                    self.generator.close()
                try:
                    self.generator = self.open_generator()
                    self.generator.open()
                except Exception as reopen_error:
                    _log(self.settings.log_file, f"reconnect failed: {reopen_error!r}")

    def run(self, command_fd: int) -> int:
        self.reply(f"ready {self.identity}")
        last_beat = time.monotonic()
        pending = b""
        armed = False  # heartbeats are enforced from the first output-on on
        tripped = False
        while True:
            now = time.monotonic()
            wait = 0.5
            if armed:
                wait = min(wait, self.settings.heartbeat_timeout_s - (now - last_beat))
            if self.on_deadline is not None:
                wait = min(wait, self.on_deadline - now)
            readable, _, _ = select.select([command_fd], [], [], max(0.0, wait))
            if readable:
                chunk = os.read(command_fd, 4096)
                if not chunk:
                    ok = self.switch_off("runner gone: its pipe closed")
                    return 0 if ok else 1
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for raw in lines:
                    command, _, argument = raw.decode("ascii", "replace").strip().partition(" ")
                    last_beat = time.monotonic()
                    if command == "on":
                        self.on_deadline = time.monotonic() + float(argument)
                        armed, tripped = True, False
                    elif command == "off":
                        self.reply(
                            "off" if self.switch_off("asked by the runner") else "off-failed"
                        )
                        armed = False  # output off: the heartbeat rule waits for the next on
                    elif command == "bye":
                        ok = self.switch_off("session ended")
                        return 0 if ok else 1
            now = time.monotonic()
            silence = now - last_beat
            if armed and not tripped and silence > self.settings.heartbeat_timeout_s:
                self.switch_off(f"no heartbeat for {silence:.2f} s")
                self.reply(f"tripped no heartbeat for {silence:.2f} s")
                tripped = True
            if self.on_deadline is not None and now > self.on_deadline:
                self.switch_off("output on longer than the runner announced")
                self.reply("tripped output on longer than the thermal budget allowed")
                tripped = True


def guardian_main(argv: list[str]) -> int:
    """Entry point of the guardian process: argv = [generator description JSON, settings JSON]."""
    from drivers.wavetek75 import Wavetek75, Wavetek75Config

    generator_config = Wavetek75Config.model_validate_json(argv[0])
    raw_settings = json.loads(argv[1])
    settings = GuardianSettings(
        heartbeat_timeout_s=float(raw_settings["heartbeat_timeout_s"]),
        off_retry_s=float(raw_settings["off_retry_s"]),
        log_file=Path(raw_settings["log_file"]),
    )
    # The runner has said which commands are unconfirmed, for the session: a guardian that
    # reconnects (a new driver each time) must not repeat it on every attempt.
    logging.getLogger("drivers.wavetek75").setLevel(logging.ERROR)
    # Ctrl-C and a closed terminal belong to the runner; the runner's death is seen on the pipe.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    out = sys.stdout

    def reply(text: str) -> None:
        try:
            out.write(text + "\n")
            out.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass  # the runner is gone; the watch notices on its pipe

    try:
        watch = _Watch(lambda: Wavetek75(generator_config), settings, reply)
    except Exception as error:
        reply(f"failed {error!r}")
        _log(settings.log_file, f"could not connect to the generator: {error!r}")
        return 2

    def on_sigterm(_signum: int, _frame: object) -> None:
        watch.switch_off("guardian got SIGTERM")
        sys.exit(0)

    signal.signal(signal.SIGTERM, on_sigterm)
    return watch.run(sys.stdin.fileno())


class Guardian:
    """The runner's handle on its guardian process."""

    def __init__(
        self,
        generator_config_json: str,
        heartbeat_timeout_s: float,
        off_retry_s: float,
        log_file: Path,
        on_trip: Callable[[str], None],
    ) -> None:
        """Start the guardian process; `wait_ready` tells when it holds its connection."""
        settings = json.dumps(
            {
                "heartbeat_timeout_s": heartbeat_timeout_s,
                "off_retry_s": off_retry_s,
                "log_file": str(log_file),
            }
        )
        log_file.parent.mkdir(parents=True, exist_ok=True)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "rig.session.guardian", generator_config_json, settings],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        assert self.process.stdin is not None and self.process.stdout is not None
        self._stdin: IO[str] = self.process.stdin
        self._stdout: IO[str] = self.process.stdout
        self._on_trip = on_trip
        self._lock = threading.Lock()
        self._answers: list[str] = []
        self._answered = threading.Condition(self._lock)
        self.identity: str | None = None
        self._listener: threading.Thread | None = None

    def wait_ready(self, timeout_s: float) -> bool:
        """True once the guardian has connected to the generator; raises if it failed."""
        if self.identity is not None:
            return True
        readable, _, _ = select.select([self._stdout], [], [], timeout_s)
        if not readable:
            if self.process.poll() is not None:
                raise GuardianError(f"the output guardian exited ({self.process.returncode})")
            return False
        first = self._stdout.readline().strip()
        if not first.startswith("ready"):
            self.kill()
            raise GuardianError(f"the output guardian did not start: {first or 'no answer'}")
        self.identity = first.removeprefix("ready").strip()
        self._listener = threading.Thread(
            target=self._listen, name="guardian-listener", daemon=True
        )
        self._listener.start()
        return True

    def kill(self) -> None:
        """Only for a guardian that never got ready (it has not watched anything yet)."""
        with contextlib.suppress(ProcessLookupError):
            self.process.kill()
        self.process.wait()

    @property
    def pid(self) -> int:
        return self.process.pid

    def _listen(self) -> None:
        for line in self._stdout:
            text = line.strip()
            if text.startswith("tripped"):
                self._on_trip(text.removeprefix("tripped").strip())
            else:
                with self._answered:
                    self._answers.append(text)
                    self._answered.notify_all()

    def _send(self, line: str) -> None:
        try:
            self._stdin.write(line + "\n")
            self._stdin.flush()
        except (BrokenPipeError, OSError, ValueError) as error:
            raise GuardianError(f"the output guardian is gone ({error})") from error

    def beat(self) -> None:
        self._send("beat")

    def announce_on(self, max_on_wall_s: float) -> None:
        self._send(f"on {max_on_wall_s:.3f}")

    def switch_off(self, timeout_s: float = 2.0) -> bool:
        """Ask the guardian to switch the output off through its connection; True if confirmed."""
        with self._answered:
            self._answers.clear()
        self._send("off")
        with self._answered:
            self._answered.wait_for(lambda: bool(self._answers), timeout=timeout_s)
            return bool(self._answers) and self._answers[0] == "off"

    def finish(self, timeout_s: float = 15.0) -> bool:
        """Normal end: the guardian switches off once more and exits; True if it exited cleanly."""
        try:
            self._send("bye")
            self._stdin.close()
        except GuardianError:
            pass
        try:
            return self.process.wait(timeout=timeout_s) == 0
        except subprocess.TimeoutExpired:
            self.process.terminate()  # its SIGTERM handler switches off too
            return False


if __name__ == "__main__":
    sys.exit(guardian_main(sys.argv[1:]))
