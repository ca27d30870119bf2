"""The lab-day runner: connect, check, upload, switch the output on, record, and stop cleanly,
with the output switched off on every way out (rig/session/README.md has the safety design).

Threads: one reader per streaming instrument (encoder, laser) and a watch on the generator
push into the recorder's queue; one writer thread owns the SessionWriter; the main thread
runs the plan, beats the guardian's heartbeat, enforces the thermal budget, checks that the
relay follows the waveform and redraws the live view. Signals only set a stop request that
the main thread acts on, so no shutdown step is ever cut short by one."""

from __future__ import annotations

import contextlib
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO, Any

import numpy as np
from rich.console import Console
from rich.markup import escape

from drivers.interfaces import AngleBatch, UploadReport
from rig.recording import SessionWriter
from rig.recording.layout import MAINS_PHASE_KEY, delay_key
from rig.session.config import TWIN, SessionConfig
from rig.session.delays import encoder_delay_s, laser_delay_s
from rig.session.guardian import Guardian, GuardianError
from rig.session.instruments import (
    Instruments,
    TwinAddresses,
    make_instruments,
    with_twin_addresses,
)
from rig.session.live_view import LiveView, SessionStatus, ThermalFigures
from rig.session.marks import MarkReader
from rig.session.monitor import SessionMonitor
from rig.session.output import GeneratorLink
from rig.session.readers import GeneratorWatch, Reconnect, StreamReader, reopen
from rig.session.recorder import FINISH_STALL_S, LaserMount, Recorder, SessionClock
from rig.session.stopping import StopControl, StopRequested, signals_request_stop
from rig.session.thermal import ThermalBudget, longest_on_run_s
from rig.session.upload import upload_waveform
from rig.waveforms import SwitchingWaveform, format_points

LOOP_PERIOD_S = 0.05
VIEW_PERIOD_S = 0.25
BUDGET_SAVE_PERIOD_S = 1.0
FIRST_DATA_TIMEOUT_S = 10.0
GUARDIAN_START_TIMEOUT_S = 20.0
GUARDIAN_ON_SLACK_S = 5.0  # beyond the thermal budget before the guardian steps in [host s]
SWITCH_INTERVAL_S = 0.0005  # interpreter lock hand-over while recording [s]
OFF_RETRY_PERIOD_S = 0.5  # while the relay keeps switching after output-off [host s]
TRUTH_RATE_HZ = 1000.0  # the twins' true states are recorded at this rate
TRUTH_STATES = ("y", "ydot", "theta", "thetadot", "current")
TWINS_LOG = "twins.log"  # in the state folder, beside the guardian's log


class SessionFault(RuntimeError):
    """The session stopped on a fault; the data up to it is in `result.path`."""

    def __init__(self, result: SessionResult) -> None:
        super().__init__(f"{result.stop_reason}; recording kept in {result.path}")
        self.result = result


@dataclass
class SessionResult:
    path: Path
    stop_reason: str
    completed: bool  # the planned duration was recorded
    faults: list[str] = field(default_factory=list)
    output_off_confirmed: bool | None = None  # None: could not be checked (no relay signal)
    samples: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)  # samples lost
    bursts: dict[str, int] = field(default_factory=dict)  # corruption bursts on each line
    inserted_bytes: dict[str, int] = field(default_factory=dict)  # bytes of noise in them
    rotations: int = 0
    signal_name: str | None = None  # the signal that stopped it, if any
    # Instruments lost and reconnected during the session, said plainly (the gaps are events).
    interruptions: list[str] = field(default_factory=list)


@contextlib.contextmanager
def _responsive_threads() -> Iterator[None]:
    """Hand the interpreter lock round more often while recording: the reader threads wait on
    serial ports whose buffers last tens of milliseconds at high rates, and must not queue
    behind the writer thread's encoding for the default 5 ms slices."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        yield
    finally:
        sys.setswitchinterval(previous)


def thermal_label(config: SessionConfig) -> str:
    # Twins have no solenoid to overheat: their budget is kept apart from the real rig's
    # (in-process twins, or `rig sim` twins announced by a time scale).
    simulated = config.generator_config.resource == TWIN or config.time_scale is not None
    return "twin" if simulated else "rig"


def _supply_metadata(config: SessionConfig) -> dict[str, str]:
    """The supply amplitude the session ran at (an identification over sessions at several
    voltages needs it per session): the twins' plant's, or the rig config's (on the real rig
    the experimenter sets the supply to it). On the twins also the effects their plant
    carries, so a recording says what it was made with."""
    if config.uses_twins and config.twins_config is not None:
        from sim_devices.twin_rig import plant_model

        plant = config.twins_config.plant
        metadata = {"supply_voltage_v": repr(plant_model(plant).values["supply.voltage"]),
                    "effects_simulated": ", ".join(plant.effects) or "none"}
        if plant.output_on_mains_phase_rad is not None:  # a prediction of the session needs it
            metadata[MAINS_PHASE_KEY] = repr(plant.output_on_mains_phase_rad)
        return metadata
    if config.rig_config is None:
        return {}
    from rig.identify.effects.configured import load_rig, rig_model

    model = rig_model(load_rig(config.rig_config))
    return {"supply_voltage_v": repr(model.values["supply.voltage"])}


class SessionRunner:
    def __init__(
        self,
        config: SessionConfig,
        *,
        config_text: str | None = None,
        console: Console | None = None,
        live: bool | None = None,
        marks: IO[str] | None = None,
        stop: threading.Event | None = None,
        on_twins: Callable[[Any], None] | None = None,
        metadata: dict[str, str] | None = None,
    ) -> None:
        """`config` must have its paths resolved (`load_session_config` does it).
        `config_text` is kept with the recording (default: the config as JSON); `marks` is
        where typed marks come from (default stdin); `stop` lets a caller end the session;
        `on_twins(twins)` is called once the twins run, with their
        `sim_devices.TwinProcess` (tests inject faults or set the supply);
        `metadata` is added to the recording's (a campaign's run, the supply voltage as set),
        over the runner's own entries."""
        self.config = config
        self.config_text = config_text or config.model_dump_json(indent=1)
        self.console = console or Console(stderr=True)
        self.live = live
        self.marks = marks
        self._stop = StopControl(stop)
        self._on_twins = on_twins
        self._extra_metadata = dict(metadata or {})
        self._recording_ended = False
        self.waveform: SwitchingWaveform = config.waveform.build()
        self.speed = config.speed  # before "twin" addresses are replaced by the twins' ones
        self.monitor = SessionMonitor()
        self.status = SessionStatus(title=config.name, duration_s=config.duration_s)
        self.budget = ThermalBudget(config.thermal, thermal_label(config), duty=self.waveform.duty)
        self._guardian: Guardian | None = None
        self._recorder: Recorder | None = None
        self._link: GeneratorLink | None = None
        self._output_on_at_s: float | None = None
        self._twins: Any = None
        self._truth_until = -math.inf
        self.clock: SessionClock | None = None  # the session clock, once the session starts
        self._encoder_reader: StreamReader[Any] | None = None
        self._off_for_encoder_loss = False  # the output was switched off while it was lost
        self._interruptions: list[str] = []

    @property
    def stop_signal(self) -> str | None:
        """The signal that stopped the session, if one did."""
        return self._stop.signal_name

    # -- planning ------------------------------------------------------------------------------

    @property
    def longest_run_s(self) -> float:
        """Longest stretch the relay signal stays constant while the waveform plays [s]."""
        levels = self.waveform.levels
        return max(
            longest_on_run_s(levels, self.waveform.point_rate),
            longest_on_run_s(1 - levels, self.waveform.point_rate),
        )

    def check_plan(self) -> None:
        """Refuse what the thermal budget cannot allow, before touching any instrument."""
        if self.budget.load_warning:
            self.console.print(f"[yellow]warning:[/] {escape(self.budget.load_warning)}")
        self.budget.check_waveform(self.waveform.levels, self.waveform.point_rate)
        self.budget.check_session(self.config.duration_s / self.speed)

    # -- the session ---------------------------------------------------------------------------

    def run(self) -> SessionResult:
        self.check_plan()
        start = datetime.now()
        path = self.config.output_path(start)
        if path.exists():  # before the twins or any instrument start
            raise FileExistsError(f"{path} already exists; choose another output name")
        with contextlib.ExitStack() as stack:
            stack.enter_context(self.budget.locked())
            stack.enter_context(signals_request_stop(self._stop))
            stack.enter_context(_responsive_threads())
            config = self.config
            if config.uses_twins:
                from sim_devices.twin_process import TwinProcess

                # In a process of their own, which outlives this one: after a SIGKILL here the
                # guardian still finds the generator to switch off.
                log_file = config.thermal.state_dir.expanduser() / TWINS_LOG
                twins = stack.enter_context(TwinProcess(config.twins_config, log_file=log_file))
                self._twins = twins
                config = with_twin_addresses(
                    config,
                    TwinAddresses(twins.encoder_port, twins.laser_port, twins.awg_resource),
                    config.twins_config,
                )
                if self._on_twins is not None:
                    self._on_twins(twins)
            return self._run_with(config, stack, start, path)
        raise AssertionError("unreachable")  # ExitStack does not swallow exceptions

    def _run_with(
        self, config: SessionConfig, stack: contextlib.ExitStack, start: datetime, path: Path
    ) -> SessionResult:
        instruments = make_instruments(config)
        guardian_ready = self._spawn_guardian(config, stack)
        # Session time 0: before any instrument is opened, so no sample can precede it.
        clock = self.clock = SessionClock(self.speed)
        identities: dict[str, str] = {}
        # The generator first, to put its output in a known state (off) before anything else;
        # the waveform goes up only once every instrument has answered.
        self._step("connecting to the generator")
        identities["generator"] = self._open(instruments.generator, stack)
        self._link = GeneratorLink(instruments.generator)
        self._step("connecting to the laser")
        identities["laser"] = self._open(instruments.laser, stack)
        self._step("connecting to the encoder board")
        identities["encoder"] = self._open(instruments.encoder, stack)
        report = self._upload()
        self._step("recording")
        first_encoder = self._first_batches(instruments.encoder.read)
        delays = _stream_delays(config, identities["encoder"])
        writer = SessionWriter(
            path,
            self._metadata(config, identities, report.note, start, delays),
            self._attachments(config),
            flush_interval_s=config.safety.flush_interval_s,
            counts_per_rev=first_encoder[-1].counts_per_rev,
            start_time_ns=clock.start_ns,
        )
        recorder = Recorder(
            writer,
            clock,
            self.monitor,
            encoder_baud=_encoder_baud(config, identities["encoder"]),
            laser_baud=config.laser_config.baud,
            encoder_delay_s=delays["encoder"],
            laser_delay_s=delays["laser"],
            laser_mount=LaserMount(config.laser_mount.zero_mm, config.laser_mount.direction),
            stall_timeout_s=config.safety.stall_timeout_s,
            on_fault=self._stop.fault,
            laser_value_bytes=2 if config.laser_config.output == "binary" else 6,
        ).start()
        self._recorder = recorder
        recorder.put_event("instruments", identities)
        recorder.put_event(
            "waveform_uploaded",
            {
                "points": report.points,
                "point_rate_hz": self.waveform.point_rate,
                "duty": self.waveform.duty,
                "verified": report.verified,
                "note": report.note,
            },
        )
        for batch in first_encoder:
            recorder.put_encoder(batch)
        stall = config.safety.stall_timeout_s
        readers: list[StreamReader[Any]] = [
            StreamReader(
                "encoder",
                instruments.encoder.read,
                lambda b: len(b.counts),
                recorder.put_encoder,
                self._stop.fault,
                stall,
                self._reconnect("encoder", reopen(instruments.encoder), clock),
            )
        ]
        self._encoder_reader = readers[0]
        readers[0].start()
        watch = GeneratorWatch(
            self._link,
            config.safety.generator_probe_interval_s,
            lambda: f"RIG {clock.now_s():.0f} S",
            self._stop.fault,
        )
        result = SessionResult(path=path, stop_reason="", completed=False)
        try:
            instruments.laser.start()
            readers.append(
                StreamReader(
                    "laser",
                    instruments.laser.read,
                    lambda b: len(b.digits),
                    recorder.put_laser,
                    self._stop.fault,
                    stall,
                    self._reconnect("laser", reopen(instruments.laser, start=True), clock),
                )
            )
            readers[1].start()
            with LiveView(self.monitor, self.status, self.console, self.live) as view:
                MarkReader(self._mark(clock), self.marks).start()
                watch.start()
                result.completed = self._record(config, clock, view, guardian_ready)
                self.status.set(phase="stopping")
                view.refresh()
        finally:
            result.output_off_confirmed = self._shutdown(
                instruments, readers, watch, recorder, clock, result
            )
            if recorder.finished:
                writer.close()
            else:  # never closed under the writer thread: what it wrote stays recoverable
                self._stop.note(
                    f"the recording could not be finished (its writer made no progress for "
                    f"{FINISH_STALL_S:.0f} s): `rig recover {writer.part_path}` keeps what it has"
                )
            self.budget.save()
        result.stop_reason = self._stop.reason or "completed"
        result.faults = list(self._stop.faults)
        result.signal_name = self._stop.signal_name
        result.samples = dict(recorder.samples)
        result.dropped = dict(recorder.dropped)
        result.bursts = dict(recorder.bursts)
        result.inserted_bytes = dict(recorder.inserted_bytes)
        result.rotations = self.monitor.snapshot().rotations
        result.interruptions = list(self._interruptions)
        return result

    def _open(self, instrument: Any, stack: contextlib.ExitStack) -> str:
        self._raise_if_stopped()
        instrument.open()
        stack.callback(_close_quietly, instrument)
        return str(instrument.identify())

    def _raise_if_stopped(self) -> None:
        if self._stop.requested:
            raise StopRequested(self._stop.reason or "stopped")

    def _step(self, text: str) -> None:
        """A set-up step, shown before the live view starts."""
        self.status.set(phase=text)
        self.console.print(f"[dim]{escape(self.config.name)}:[/] {escape(text)}")

    def _upload(self) -> UploadReport:
        """The waveform to the generator, with a progress bar on a terminal."""
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        assert self._link is not None
        self._step(f"uploading {self.waveform.n_points} points")
        columns = (TextColumn("uploading"), BarColumn(), MofNCompleteColumn())
        show = self.console.is_terminal if self.live is None else self.live
        with Progress(*columns, console=self.console, transient=True, disable=not show) as bar:
            task = bar.add_task("points", total=self.waveform.n_points)

            def progress(sent: int, total: int) -> None:
                self._raise_if_stopped()
                self.status.set(phase=f"uploading {sent}/{total} points")
                bar.update(task, completed=sent)

            report = upload_waveform(self._link, self.waveform, progress=progress)
        self.console.print(f"[dim]{escape(self.config.name)}:[/] {escape(report.note)}")
        return report

    def _first_batches(self, read: Callable[[float], AngleBatch]) -> list[AngleBatch]:
        """Read until the encoder delivers samples (it answers and streams); those batches
        are recorded too."""
        batches: list[AngleBatch] = []
        deadline = time.monotonic() + FIRST_DATA_TIMEOUT_S
        while time.monotonic() < deadline:
            self._raise_if_stopped()
            batch = read(0.1)
            batches.append(batch)
            if len(batch.host_time_ns):
                return batches
        raise TimeoutError(f"encoder: no samples within {FIRST_DATA_TIMEOUT_S:.0f} s of opening")

    def _reconnect(self, name: str, again: Callable[[], None], clock: SessionClock) -> Reconnect:
        """A lost port is reopened by its path; the gap is two events and a line of the
        summary."""
        lost_at: list[float] = []

        def on_lost(error: str) -> None:
            lost_at.append(clock.now_s())
            self._event(clock, "disconnected", {"instrument": name, "error": error})

        def on_back(gap_host_s: float) -> None:
            gap_s = gap_host_s * self.speed
            self._event(clock, "reconnected", {"instrument": name, "gap_s": round(gap_s, 3)})
            self._interruptions.append(
                f"{name}: lost at {lost_at[-1]:.1f} s, reconnected {gap_s:.1f} s later"
            )

        timeout_s = self.config.safety.reconnect_timeout_s
        return Reconnect(again, timeout_s, on_lost, on_back)

    def _mark(self, clock: SessionClock) -> Callable[[str], None]:
        def on_mark(text: str) -> None:
            if self._recorder is not None:
                self._recorder.put_event("mark", {"text": text})
            self.status.add_event(clock.now_s(), f"mark: {text}")

        return on_mark

    # -- recording -----------------------------------------------------------------------------

    def record_event(
        self, kind: str, detail: dict[str, Any] | None = None, time_ns: int | None = None
    ) -> bool:
        """An event from outside the runner (a campaign's flick), at `time_ns` on the session
        clock (default now); False if the recording has not started (or has ended) and it
        could not be kept."""
        if self._recorder is None or self.clock is None or self._recording_ended:
            return False
        self._event(self.clock, kind, detail, time_ns)
        return True

    def _event(
        self,
        clock: SessionClock,
        kind: str,
        detail: dict[str, Any] | None = None,
        time_ns: int | None = None,
    ) -> None:
        assert self._recorder is not None
        at = self._recorder.put_event(kind, detail, time_ns)
        text = kind if not detail else f"{kind} {json.dumps(detail, default=str)[:70]}"
        self.status.add_event((at - clock.start_ns) * 1e-9, text)

    def _record(
        self,
        config: SessionConfig,
        clock: SessionClock,
        view: LiveView,
        guardian_ready: Callable[[float], Guardian | None],
    ) -> bool:
        """The main loop; returns True when the planned duration was recorded."""
        safety = config.safety
        self.status.set(phase="lead-in")
        lead_in_end = clock.now_s() + config.lead_in_s
        while clock.now_s() < lead_in_end or self._guardian is None:
            if self._stop.requested:
                return False
            if self._guardian is None:
                self._guardian = guardian_ready(LOOP_PERIOD_S)
            self._tick(view)
        if self.monitor.snapshot().switching_level != 0:
            self._stop.fault(
                "the relay signal is on although the output is off: the generator did not "
                "take the output-off command (check its command table)"
            )
            return False
        self._switch_on(clock)
        end = self._output_on_at_s + config.duration_s  # type: ignore[operator]
        last_view = last_save = last_beat = 0.0
        paused = False
        while not self._stop.requested:
            now_s = clock.now_s()
            if now_s >= end:
                return True
            wall = time.monotonic()
            if wall - last_beat >= safety.heartbeat_interval_s:
                self._beat()
                last_beat = wall
            if paused:
                if self.budget.rest_remaining_s() <= 0:
                    self._switch_on(clock, resume=True)
                    paused = False
            elif self.budget.available_on_s() <= 0:
                if config.thermal.on_exhausted == "stop":
                    self._stop.request("thermal budget used up: stopped early")
                    return False
                self._switch_off(clock, "thermal budget used up: resting")
                self._event(clock, "thermal_pause", {"rest_s": config.thermal.rest_s})
                paused = True
            elif self._relay_watchable(clock):
                self._check_relay_follows(clock)
            if wall - last_save >= BUDGET_SAVE_PERIOD_S:
                self.budget.save()
                self._forward_truth(clock)
                last_save = wall
            if wall - last_view >= VIEW_PERIOD_S:
                self._update_thermal_view()
                view.refresh()
                last_view = wall
            time.sleep(LOOP_PERIOD_S)
        return False

    def _relay_watchable(self, clock: SessionClock) -> bool:
        """Whether the encoder board (the relay signal) is there; while it is lost, the output
        follows `safety.on_encoder_loss`, and goes back on when it returns."""
        reader = self._encoder_reader
        if reader is None or reader.connected:
            if self._off_for_encoder_loss:
                self._off_for_encoder_loss = False
                self._switch_on(clock, resume=True, event="output_resumed")
            return True
        if self.config.safety.on_encoder_loss == "output_off" and not self._off_for_encoder_loss:
            self._switch_off(clock, "encoder lost: the relay signal cannot be watched")
            self._off_for_encoder_loss = True
        return False

    def _tick(self, view: LiveView) -> None:
        self._beat()
        self._update_thermal_view()
        view.refresh()
        time.sleep(LOOP_PERIOD_S)

    def _beat(self) -> None:
        if self._guardian is None:
            return
        try:
            self._guardian.beat()
        except GuardianError as error:
            self._stop.fault(f"output guardian lost: {error}")

    def _spawn_guardian(
        self, config: SessionConfig, stack: contextlib.ExitStack
    ) -> Callable[[float], Guardian | None]:
        """Start the guardian now (it takes a second to connect); the returned function waits
        for it. However the session ends, the stack ends the guardian too."""
        safety = config.safety
        log_file = config.thermal.state_dir.expanduser() / "guardian.log"
        guardian = Guardian(
            config.generator_config.model_dump_json(),
            safety.heartbeat_timeout_s,
            safety.off_retry_s,
            log_file,
            on_trip=lambda reason: self._stop.fault(f"output guardian switched off: {reason}"),
        )
        stack.callback(self._end_guardian, guardian)
        deadline = time.monotonic() + GUARDIAN_START_TIMEOUT_S

        def wait(timeout_s: float) -> Guardian | None:
            try:
                if guardian.wait_ready(timeout_s):
                    return guardian
            except GuardianError as error:
                self._stop.fault(str(error))
                return None
            if time.monotonic() > deadline:
                self._stop.fault(
                    f"the output guardian did not start within {GUARDIAN_START_TIMEOUT_S:.0f} s"
                )
            return None

        return wait

    @staticmethod
    def _end_guardian(guardian: Guardian) -> None:
        if guardian.identity is None:
            guardian.kill()  # it never watched anything: the output was never switched on
        else:
            guardian.finish()  # it switches the output off once more, then exits

    def _switch_on(
        self, clock: SessionClock, resume: bool = False, event: str = "thermal_resume"
    ) -> None:
        assert self._link is not None and self._guardian is not None
        self.budget.output_on()
        # The guardian's own limit: what the budget allows now (host seconds), plus slack.
        allowed_wall = min(self.budget.available_on_s(), 1e6) + GUARDIAN_ON_SLACK_S
        self._guardian.announce_on(allowed_wall)
        # Output events are stamped just before the command: the relay cannot move earlier.
        commanded_ns = clock.now_ns()
        self._link.set_output(True)
        commanded_s = (commanded_ns - clock.start_ns) * 1e-9
        self._output_on_at_s = self._output_on_at_s if resume else commanded_s
        self.monitor.mark_relay(commanded_s)
        self.status.set(output_on=True, phase="recording", origin_s=self._output_on_at_s)
        self._event(clock, event if resume else "output_on", time_ns=commanded_ns)

    def _switch_off(self, clock: SessionClock, why: str) -> list[str]:
        """Output off through every connection there is; returns which ones confirmed it."""
        confirmed = []
        commanded_ns = clock.now_ns()
        if self._link is not None:
            try:
                self._link.set_output(False)
                confirmed.append("runner")
            except Exception as error:  # the generator is gone: the guardian tries its own way
                self._stop.note(f"generator: output off failed: {error}")
        if self._guardian is not None:
            with contextlib.suppress(GuardianError):
                if self._guardian.switch_off():
                    confirmed.append("guardian")
        was_on = self.budget.is_on
        self.budget.output_off()
        self.status.set(output_on=False, phase=why)
        if was_on and self._recorder is not None:
            self._event(
                clock,
                "output_off",
                {"reason": why, "confirmed_by": confirmed},
                time_ns=commanded_ns,
            )
        return confirmed

    def _check_relay_follows(self, clock: SessionClock) -> None:
        """While the output is on the relay signal must change at least once per longest run
        of the waveform (plus slack), counting only time it was seen (a gap in the data is
        no evidence): else the generator is not playing it."""
        if math.isinf(self.longest_run_s):
            return
        snapshot = self.monitor.snapshot()
        if snapshot.relay_seen_at_mark_s is None:
            return  # the samples from output-on have not come through yet
        limit = self.longest_run_s + self.config.safety.switching_margin_s
        since = max(snapshot.relay_seen_at_change_s, snapshot.relay_seen_at_mark_s)
        still = snapshot.relay_seen_s - since
        if still > limit:
            level = "on" if snapshot.switching_level else "off"
            self._stop.fault(
                f"the relay signal has stayed {level} for {still:.1f} s while the waveform "
                f"never holds a level longer than {self.longest_run_s:.2f} s: the generator "
                "is not playing it (output command not taken, or wiring)"
            )

    def _update_thermal_view(self) -> None:
        self.status.set(
            thermal=ThermalFigures(
                heated_s=self.budget.heated_s(),
                max_on_s=self.config.thermal.max_on_s,
                counting=self.config.thermal.counting.value,
                rest_remaining_s=self.budget.rest_remaining_s(),
            )
        )

    # -- stopping ------------------------------------------------------------------------------

    def _shutdown(
        self,
        instruments: Instruments,
        readers: list[StreamReader[Any]],
        watch: GeneratorWatch,
        recorder: Recorder,
        clock: SessionClock,
        result: SessionResult,
    ) -> bool | None:
        """Every way out comes here: output off first, then the data is closed."""
        why = self._stop.reason or "completed"
        self._switch_off(clock, why)
        watch.stop()
        off_confirmed = self._confirm_off(clock, readers[0])
        for reader in readers:
            reader.stop()
        with contextlib.suppress(Exception):  # a lost laser cannot be stopped; its data is in
            instruments.laser.stop()
            recorder.put_laser(instruments.laser.read(0.0))
        if self._stop.faults:
            for fault in self._stop.faults:
                recorder.put_event("fault", {"message": fault})
        self._forward_truth(clock)
        self._recording_ended = True
        recorder.finish(
            {"reason": why, "completed": result.completed, "output_off_confirmed": off_confirmed}
        )
        return off_confirmed

    def _confirm_off(self, clock: SessionClock, encoder_reader: StreamReader[Any]) -> bool | None:
        """Watch the relay signal until it has been seen off longer than the waveform's
        longest on-stretch; while it keeps switching, send off again. None if it cannot be
        watched (the encoder stream is gone)."""
        safety = self.config.safety
        longest_on = longest_on_run_s(self.waveform.levels, self.waveform.point_rate)
        quiet_needed = (0.0 if math.isinf(longest_on) else longest_on) + safety.switching_margin_s
        self.monitor.mark_relay(clock.now_s())
        give_up = time.monotonic() + safety.off_retry_s
        last_retry = time.monotonic()
        while time.monotonic() < give_up:
            if not encoder_reader.is_alive() or not encoder_reader.connected:
                return None
            snapshot = self.monitor.snapshot()
            seen_at_off = snapshot.relay_seen_at_mark_s
            if seen_at_off is None:  # the samples from output-off on have not come through yet
                time.sleep(LOOP_PERIOD_S)
                continue
            changed_since_off = snapshot.relay_seen_at_change_s > seen_at_off
            quiet = snapshot.relay_seen_s - max(snapshot.relay_seen_at_change_s, seen_at_off)
            if snapshot.switching_level == 0 and quiet >= quiet_needed:
                return True
            still_switching = snapshot.switching_level != 0 or changed_since_off
            if still_switching and time.monotonic() - last_retry > OFF_RETRY_PERIOD_S:
                last_retry = time.monotonic()
                self.status.set(phase="OUTPUT STILL ON: sending off again")
                confirmed = self._switch_off(clock, "the relay kept switching after output-off")
                self._event(clock, "output_off_retry", {"confirmed_by": confirmed})
            time.sleep(LOOP_PERIOD_S)
        self._stop.note(
            f"OUTPUT MAY STILL BE ON: the relay signal kept switching for {safety.off_retry_s:.0f}"
            " s after output-off; switch the generator off by hand"
        )
        return False

    # -- what the recording keeps ----------------------------------------------------------------

    def _metadata(
        self,
        config: SessionConfig,
        identities: dict[str, str],
        upload_note: str,
        start: datetime,
        delays: dict[str, float],
    ) -> dict[str, str]:
        waveform = self.waveform
        metadata = {
            "name": config.name,
            "operator": config.operator,
            "notes": config.notes,
            "started": start.isoformat(timespec="seconds"),
            "duration_s": f"{config.duration_s:g}",
            "lead_in_s": f"{config.lead_in_s:g}",
            "waveform": waveform.label or repr(waveform),
            "waveform_points": str(waveform.n_points),
            "waveform_point_rate_hz": f"{waveform.point_rate:.12g}",
            "waveform_duty": f"{waveform.duty:.6f}",
            "upload_note": upload_note,
            "thermal_budget": self.budget.describe(),
            "time_scale": f"{self.speed:g}",
            "simulated": "true" if self.config.uses_twins else "false",
            "rig_config": str(config.rig_config or ""),
        }
        metadata.update({f"{name}_identity": text for name, text in identities.items()})
        metadata.update(_supply_metadata(self.config))  # the config as given: "twin" ports
        if self._twins is not None:  # the supply twin may have been set since the config
            metadata["supply_voltage_v"] = repr(self._twins.supply.voltage())
        # Taken out of the recorded times; a refit from the stored receive times needs them too.
        metadata.update({delay_key(name): f"{delay:.9g}" for name, delay in delays.items()})
        metadata.update(self._extra_metadata)
        return metadata

    def _attachments(self, config: SessionConfig) -> list[tuple[str, str, bytes]]:
        attachments = [
            ("session.toml", "application/toml", self.config_text.encode()),
            ("waveform.txt", "text/plain", format_points(self.waveform).encode()),
        ]
        if config.rig_config is not None and config.rig_config.is_file():
            attachments.append(("rig.toml", "application/toml", config.rig_config.read_bytes()))
        return attachments

    def _forward_truth(self, clock: SessionClock) -> None:
        """Pass the plant's true states since the last call to the recording, at
        `TRUTH_RATE_HZ` (twin sessions only)."""
        twins, recorder = self._twins, self._recorder
        if twins is None or recorder is None:
            return
        since = None if math.isinf(self._truth_until) else self._truth_until
        truth = twins.plant.truth(since=since)
        grid_hz = twins.config.plant.history_rate_hz
        index = np.round(truth.t * grid_hz).astype(np.int64)
        keep = index % max(1, round(grid_hz / TRUTH_RATE_HZ)) == 0
        if not keep.any():
            return
        times = truth.t[keep]
        session_ns = clock.from_monotonic(twins.clock.monotonic_ns_of(times))
        after_start = session_ns >= clock.start_ns
        states = truth.states[keep][after_start]
        recorder.put_truth(
            session_ns[after_start],
            {name: states[:, column] for column, name in enumerate(TRUTH_STATES)},
        )
        self._truth_until = float(times[-1])


def _encoder_baud(config: SessionConfig, protocol: str) -> int:
    encoder = config.encoder_config
    if protocol in ("legacy-a7", "rigenc-v1"):
        return encoder.baud_of(protocol)  # type: ignore[arg-type]
    return encoder.legacy.baud


def _stream_delays(config: SessionConfig, protocol: str) -> dict[str, float]:
    """Each stream's delay from a sample to its last byte on the wire [s] (config.sync, else
    from how the instrument sends)."""
    sync = config.sync
    encoder = sync.encoder_delay_s
    if encoder is None:
        encoder = encoder_delay_s(config.encoder_config, protocol)
    laser = sync.laser_delay_s
    if laser is None:
        laser = laser_delay_s(config.laser_config)
    return {"encoder": encoder, "laser": laser}


def _close_quietly(instrument: Any) -> None:
    with contextlib.suppress(Exception):  # closing a lost instrument must not hide the cause
        instrument.close()


def run_session(config: SessionConfig, **options: Any) -> Path:
    """Run one session (see SessionRunner) and return the recording's path. Raises
    SessionFault, after closing the recording, if an instrument failed."""
    result = SessionRunner(config, **options).run()
    if result.faults:
        raise SessionFault(result)
    return result.path
