"""All the twins in a process of their own, which outlives the program that started it.

A session on the twins must show the safety the rig has: when the runner dies (even by
SIGKILL) its guardian switches the generator off. That needs a generator that is still there,
so the twins run in a separate process in its own process session (a Ctrl-C on the terminal
reaches only the runner). `TwinProcess` starts it and is its owner's handle: the addresses
for the drivers, a replica of the plant clock, and calls into the `TwinRig` by attribute path
(`twins.inject(fault)`, `twins.awg.snapshot()`, `twins.plant.kick(30.0)`, `twins.truth()`).

The process ends by itself when nobody needs it any more: when its owner closes it, at once;
when its owner is gone without closing it (the kernel closes the owner's end of their socket
on any death), as soon as nothing is connected to the generator twin (the guardian hangs up
once it has switched the output off), at the latest after `linger_s`. Every change of the
generator's output is logged with its host time, so the delay from a runner's death to
output-off can be read afterwards (`OUTPUT_LINE`)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sim_devices.clock import PlantClock
from sim_devices.config import Fault, TwinsConfig

START_TIMEOUT_S = 180.0  # numba may compile the plant's simulator in a fresh process
POLL_S = 0.02  # how often the process looks at its owner and the generator's output
LINGER_S = 60.0  # without an owner, the longest the twins wait for the generator's clients
HANG_UP_GRACE_S = 1.0  # no client this long after the owner left: nobody needs the twins
# One line per change of the generator twin's output; `output_changes` reads them back.
OUTPUT_LINE = re.compile(r"generator output (on|off) at monotonic_ns=(\d+)")


class TwinProcessError(RuntimeError):
    """The twins' process did not start, failed a call, or is gone."""


def _log(log_file: Path | None, message: str) -> None:
    line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} twins[{os.getpid()}]: {message}"
    if log_file is not None:
        with contextlib.suppress(OSError), log_file.open("a", encoding="utf-8") as handle:
            handle.write(line + "\n")
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


def output_changes(log_file: Path) -> list[tuple[bool, int]]:
    """The generator twin's output changes in a twins log: (on, host monotonic ns)."""
    text = log_file.read_text(encoding="utf-8") if log_file.is_file() else ""
    return [(on == "on", int(ns)) for on, ns in OUTPUT_LINE.findall(text)]


def _resolve(root: object, path: str) -> Any:
    target = root
    for name in path.split("."):
        if name.startswith("_"):
            raise AttributeError(f"{path}: private attributes are not served")
        target = getattr(target, name)
    return target


class _Server:
    """The twins' process: serves its owner's calls and logs the generator's output."""

    def __init__(self, connection: Connection, log_file: Path | None, linger_s: float) -> None:
        from sim_devices.twin_rig import TwinRig

        self.connection = connection
        self.log_file = log_file
        self.linger_s = linger_s
        config_json, options = connection.recv()
        self.twins = TwinRig(TwinsConfig.model_validate_json(config_json), **options)
        self._logged_changes = 0

    def run(self) -> int:
        twins = self.twins.start()
        try:
            # The simulator is loaded (or compiled) by its first step: here, before anyone
            # connects, not while a driver waits for a reply within its timeout.
            twins.plant.advance_to(twins.now())
            clock = twins.clock
            self.connection.send(
                {
                    "encoder_port": twins.encoder_port,
                    "laser_port": twins.laser_port,
                    "awg_resource": twins.awg_resource,
                    "speed": clock.speed,
                    "seed": twins.seed,
                    "start_monotonic_ns": clock.monotonic_ns_of(0.0),
                    "start_epoch_ns": clock.epoch_ns_of(0.0),
                }
            )
            _log(
                self.log_file,
                f"started: encoder {twins.encoder_port}, laser {twins.laser_port}, "
                f"generator {twins.awg_resource}",
            )
            if self._serve_owner():
                self._linger()
        finally:
            self._log_output_changes()
            twins.stop()
            _log(self.log_file, "stopped")
        return 0

    def _serve_owner(self) -> bool:
        """Answer calls until the owner closes us (False) or is gone (True)."""
        while True:
            self._log_output_changes()
            try:
                if not self.connection.poll(POLL_S):
                    continue
                request = self.connection.recv()
            except (EOFError, OSError):
                return True
            if request == "close":
                with contextlib.suppress(OSError):
                    self.connection.send(("ok", None))
                return False
            path, call, args, kwargs = request
            try:
                target = _resolve(self.twins, path)
                answer = ("ok", target(*args, **kwargs) if call else target)
            except Exception as error:  # the caller gets it; the twins go on
                answer = ("error", f"{path}: {error!r}")
            try:
                self.connection.send(answer)
            except OSError:
                return True

    def _linger(self) -> None:
        """The owner is gone: keep the generator there while a client (its guardian) is
        connected, so the output can be switched off; then end."""
        awg = self.twins.awg
        self._log_output_changes()
        _log(
            self.log_file,
            f"the owner is gone; the generator has {awg.connections} connection(s): waiting "
            f"for them to close (at most {self.linger_s:.0f} s)",
        )
        give_up = time.monotonic() + self.linger_s
        quiet_since: float | None = None
        while time.monotonic() < give_up:
            self._log_output_changes()
            now = time.monotonic()
            if awg.connections:
                quiet_since = None
            elif quiet_since is None:
                quiet_since = now
            elif now - quiet_since >= HANG_UP_GRACE_S:
                return
            time.sleep(POLL_S)
        _log(self.log_file, f"still connected after {self.linger_s:.0f} s: stopping anyway")

    def _log_output_changes(self) -> None:
        changes = self.twins.awg.output_changes()
        for plant_s, on in changes[self._logged_changes :]:
            monotonic_ns = self.twins.clock.monotonic_ns_of(plant_s)
            _log(
                self.log_file,
                f"generator output {'on' if on else 'off'} at monotonic_ns={monotonic_ns} "
                f"(plant time {plant_s:.4f} s)",
            )
        self._logged_changes = len(changes)


def serve(argv: list[str]) -> int:
    """The twins' process: argv = [socket fd, log file or "", linger seconds]."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the terminal's signals belong to the owner
    signal.signal(signal.SIGHUP, signal.SIG_IGN)

    def on_sigterm(_signum: int, _frame: object) -> None:
        raise SystemExit(0)  # through `run`'s finally: the twins stop, their folder goes

    signal.signal(signal.SIGTERM, on_sigterm)
    log_file = Path(argv[1]) if argv[1] else None
    try:
        server = _Server(Connection(int(argv[0])), log_file, float(argv[2]))
    except Exception as error:  # a config the owner validated should not fail here
        _log(log_file, f"could not start the twins: {error!r}")
        return 2
    return server.run()


class _Remote:
    """An attribute path into the remote `TwinRig`: attributes extend it, a call calls it."""

    def __init__(self, owner: TwinProcess, path: str) -> None:
        self._owner = owner
        self._path = path

    def __getattr__(self, name: str) -> _Remote:
        return _Remote(self._owner, f"{self._path}.{name}")

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._owner.call(self._path, *args, **kwargs)


class TwinProcess:
    """The owner's handle on the twins' process (see the module's doc)."""

    def __init__(
        self,
        config: TwinsConfig,
        log_file: Path | None = None,
        linger_s: float = LINGER_S,
        **options: Any,
    ) -> None:
        """`options` are `TwinRig`'s (speed, seed, run_dir); `log_file` receives the
        process's log (its start, the generator's output changes, its end)."""
        self.config = config
        self._options = (config.model_dump_json(), options)
        self.log_file = log_file
        self._linger_s = linger_s
        self._process: subprocess.Popen[bytes] | None = None
        self._connection: Connection | None = None
        self._lock = threading.Lock()
        self._kept: dict[str, Any] = {}
        self._keep_at_close: tuple[str, ...] = ()
        self.encoder_port = self.laser_port = self.awg_resource = ""
        self.seed = 0
        self.clock = PlantClock()

    # ------------------------------------------------------------------ life cycle
    def start(self) -> TwinProcess:
        ours, theirs = socket.socketpair()
        if self.log_file is not None:
            self.log_file.parent.mkdir(parents=True, exist_ok=True)
        with theirs:
            self._process = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    "import sys; from sim_devices.twin_process import serve; "
                    "sys.exit(serve(sys.argv[1:]))",
                    str(theirs.fileno()),
                    "" if self.log_file is None else str(self.log_file),
                    repr(self._linger_s),
                ],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        self._connection = Connection(ours.detach())
        try:
            self._connection.send(self._options)
            if not self._connection.poll(START_TIMEOUT_S):
                raise TwinProcessError(f"the twins did not start within {START_TIMEOUT_S:.0f} s")
            hello = self._connection.recv()
        except (EOFError, OSError) as error:
            self._end_process()
            raise TwinProcessError(f"the twins' process exited at start ({error!r})") from error
        except BaseException:
            self._end_process()
            raise
        self.encoder_port = hello["encoder_port"]
        self.laser_port = hello["laser_port"]
        self.awg_resource = hello["awg_resource"]
        self.seed = hello["seed"]
        self.clock = PlantClock.started_at(
            hello["speed"], hello["start_monotonic_ns"], hello["start_epoch_ns"]
        )
        return self

    def keep_at_close(self, *paths: str) -> None:
        """Fetch these (argument-less calls, e.g. "truth", "awg.snapshot") when closing, so
        they can still be called afterwards (tests compare a recording with the truth)."""
        self._keep_at_close = paths

    def close(self) -> None:
        """Stop the twins and wait for their process to end."""
        if self._connection is None:
            return
        try:
            for path in self._keep_at_close:
                self._kept[path] = self.call(path)
            with self._lock:
                self._connection.send("close")
                self._connection.recv()
        except (TwinProcessError, EOFError, OSError):
            pass  # already gone: the wait below tells
        finally:
            self._connection.close()
            self._connection = None
            self._end_process()

    def _end_process(self, timeout_s: float = 15.0) -> None:
        if self._process is None:
            return
        try:
            self._process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._process.terminate()
            self._process.wait(timeout_s)

    @property
    def pid(self) -> int:
        assert self._process is not None, "not started"
        return self._process.pid

    __enter__ = start

    def __exit__(self, *exception: object) -> None:
        self.close()

    # ------------------------------------------------------------------ calls into the twins
    def call(self, path: str, *args: Any, **kwargs: Any) -> Any:
        """Call `TwinRig.<path>(*args, **kwargs)` in the twins' process."""
        return self._request(path, True, args, kwargs)

    def get(self, path: str) -> Any:
        """The value of `TwinRig.<path>` in the twins' process."""
        return self._request(path, False, (), {})

    def _request(self, path: str, call: bool, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
        if self._connection is None:
            if call and not args and not kwargs and path in self._kept:
                return self._kept[path]
            raise TwinProcessError(f"{path}: the twins have stopped")
        with self._lock:
            try:
                self._connection.send((path, call, args, kwargs))
                status, value = self._connection.recv()
            except (EOFError, OSError) as error:
                raise TwinProcessError(f"{path}: the twins' process is gone") from error
        if status != "ok":
            raise TwinProcessError(value)
        return value

    def __getattr__(self, name: str) -> _Remote:
        if name.startswith("_"):
            raise AttributeError(name)
        return _Remote(self, name)

    # ------------------------------------------------------------------ as TwinRig
    def now(self) -> float:
        """Current plant time [s]."""
        return self.clock.now()

    def inject(self, fault: Fault) -> Fault:
        return self.call("inject", fault)  # type: ignore[no-any-return]

    def wait_until(self, plant_time: float) -> None:
        """Sleep until the plant reaches `plant_time`; its truth covers it then."""
        while (delay := self.clock.wall_delay(plant_time)) > 0:
            time.sleep(min(delay, 0.05))
        self.call("wait_until", plant_time)
