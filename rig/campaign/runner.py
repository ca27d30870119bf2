"""The campaign runner: the runs of the plan one after another, each a session of the session
runner (rig.session: its guardian, relay checks and output-off on every way out), with the
supply set before it, the flick given during it, the rests the thermal budget needs between
them, and its recording classified after it. The state file is written before and after every
run, so a campaign killed at any moment resumes where it stopped (`resume`): a run whose
recording is complete is classified and never run again; a run cut short has its `.mcap.part`
recovered (kept as an attempt) and is run again.

Between runs no session runs and the output is off (each session switched it off on its way
out; after a kill, that session's guardian did).

On the twins, one process of them serves the whole campaign (starting and closing one per run
cost more than a run's recording at 8×): each session addresses them as it would a rig's
instruments, and before each run their plant is put back at rest with that run's flick and
their supply is set. Killed, the campaign leaves them to its running session's guardian, as a
session leaves its own (`sim_devices.twin_process`)."""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from rich.console import Console

from drivers.interfaces import SupplyVoltage
from rig.campaign.classify import classify_recording, regime_text
from rig.campaign.config import CampaignConfig, load_campaign_config, resolve
from rig.campaign.operator import OperatorGone, VariacSupply, flick_prompt
from rig.campaign.plan import Run, plan_runs, run_on_time_s, schedule, time_left_s
from rig.campaign.progress import CampaignProgress
from rig.campaign.results import RESULT_NAMES, write_results
from rig.campaign.state import (
    STATE_NAME,
    CampaignState,
    RunRecord,
    load_state,
    save_state,
    state_path,
)
from rig.config.loading import load_toml_config
from rig.recording import read_session
from rig.recording.writer import part_path_for
from rig.session.config import SessionConfig, load_session_config
from rig.session.instruments import TwinAddresses, with_twin_addresses
from rig.session.runner import TWINS_LOG, SessionResult, SessionRunner, thermal_label
from rig.session.stopping import StopControl, StopRequested, signals_request_stop
from rig.session.thermal import (
    SessionLockedError,
    ThermalBudget,
    ThermalBudgetError,
    ThermalConfig,
)
from sim_devices.config import Flick
from sim_devices.twin_process import TwinProcess, TwinProcessError

CONFIG_COPY = "campaign.toml"
RUNS_FOLDER = "runs"
REPLACED_FOLDER = "replaced"  # an earlier campaign, kept until --force's new one completes
POLL_S = 0.1
FIRST_OVERHEAD_GUESS_S = 5.0  # per run beyond its recording, until one has been measured [s]
FAILURES_IN_A_ROW = 2  # the campaign stops after this many runs in a row failed


class CampaignStopped(RuntimeError):
    """A signal or the operator stopped the campaign; `signal_name` says which signal."""

    def __init__(self, reason: str, signal_name: str | None = None) -> None:
        super().__init__(reason)
        self.signal_name = signal_name


@dataclass
class CampaignOutcome:
    folder: Path
    done: int
    total: int
    failed: list[str]  # run ids whose last attempt failed
    map_path: Path
    stop_reason: str
    signal_name: str | None


def start_campaign(config_path: Path, folder: Path, force: bool = False) -> CampaignState:
    """A new campaign in `folder`: the config copied there, every run pending. Refuses a
    folder that holds a campaign unless `force`: that campaign's files are then moved into
    `folder/replaced/`, removed once the new campaign has done every run."""
    config = load_campaign_config(config_path)
    _check_template(config)
    if state_path(folder).exists():
        if not force:
            raise FileExistsError(
                f"{folder} holds a campaign ({STATE_NAME}); continue it with --resume {folder}, "
                "or start "
                "afresh with --force (it is replaced once the new one has done every run)"
            )
        replaced = folder / REPLACED_FOLDER
        shutil.rmtree(replaced, ignore_errors=True)
        replaced.mkdir()
        for name in (STATE_NAME, CONFIG_COPY, RUNS_FOLDER, *RESULT_NAMES):
            if (folder / name).exists():
                (folder / name).rename(replaced / name)
        for figure in folder.glob("distribution-*.png"):
            figure.rename(replaced / figure.name)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / RUNS_FOLDER).mkdir(exist_ok=True)
    shutil.copyfile(config_path, folder / CONFIG_COPY)
    state = CampaignState(
        name=config.name,
        config_file=str(config_path.resolve()),
        runs=[RunRecord(run) for run in plan_runs(config)],
    )
    save_state(state, folder)
    return state


def load_campaign(folder: Path) -> tuple[CampaignConfig, CampaignState]:
    """The campaign in `folder`: its config (the copy kept there, paths as the original's)."""
    state = load_state(folder)
    copy = folder / CONFIG_COPY
    config = resolve(load_toml_config(copy, CampaignConfig), Path(state.config_file).parent)
    planned = [run.run_id for run in plan_runs(config)]
    if planned != [record.run.run_id for record in state.runs]:
        raise ValueError(f"{copy}: its grid no longer matches {folder / STATE_NAME}")
    return config, state


def _check_template(config: CampaignConfig) -> SessionConfig:
    template = load_session_config(config.session)
    if config.supply.kind == "programmable" and not template.uses_twins:
        raise ValueError(
            f"{config.session}: supply.kind = 'programmable' needs a programmable supply, and "
            "only the twins have one (no driver for a real one yet); use kind = 'variac'"
        )
    if config.grid.subtended_angle_deg is None and template.rig_config is None:
        raise ValueError(
            "grid.subtended_angle_deg: not given, and the session template names no rig config"
        )
    return template


class CampaignRunner:
    def __init__(
        self,
        config: CampaignConfig,
        state: CampaignState,
        folder: Path,
        console: Console | None = None,
        live: bool | None = None,
        answers: IO[str] | None = None,
        on_session: Callable[[SessionRunner, Run], None] | None = None,
    ) -> None:
        """`answers` is where the operator's answers come from (default stdin);
        `on_session(runner, run)` is called before each session starts (a benchmark times)."""
        self.config = config
        self.state = state
        self.folder = folder
        self.console = console or terminal_console()
        self.template = _check_template(config)
        self.speed = self.template.speed
        self._twins: TwinProcess | None = None  # the campaign's, while it runs on the twins
        self.angle_deg = self._angle()
        self.progress = CampaignProgress(f"campaign {config.name}", self.console, live)
        self._stop = StopControl(None)
        self._session_stop = threading.Event()  # ends the running session from request_stop
        self._answers = answers if answers is not None else sys.stdin
        self._on_session = on_session
        self._variac: VariacSupply | None = None
        self._variac_at: float | None = None
        self._overheads: list[float] = []
        self._failures_in_a_row = 0

    def _angle(self) -> float:
        if self.config.grid.subtended_angle_deg is not None:
            return self.config.grid.subtended_angle_deg
        from rig.config.rig import load_rig_config

        assert self.template.rig_config is not None  # _check_template made sure
        return load_rig_config(self.template.rig_config).pendulums.subtended_angle_deg

    # -- the campaign ----------------------------------------------------------------------

    def run(self) -> CampaignOutcome:
        reason, signal_name = "completed", None
        with signals_request_stop(self._stop), self.progress.shown():
            try:
                # The analysis's imports once, before the first run rather than after it.
                importlib.import_module("rig.analysis.report")
                self._settle_leftovers()
                with self._twins_running():
                    for record in self.state.runs:
                        if record.status == "done":
                            continue
                        self._raise_if_stopped()
                        self._run(record)
            except CampaignStopped as stopped:
                reason, signal_name = str(stopped), stopped.signal_name
            except OperatorGone as error:
                reason = f"stopped: {error}"
            except TwinProcessError as error:  # not started, or gone between runs
                reason = f"stopped: the twins failed: {error}"
            finally:
                self.state.stops.append({"reason": reason, "at": time.strftime("%FT%T")})
                save_state(self.state, self.folder)
        map_path = write_results(self.state, self.angle_deg, self.folder, figures=True)
        failed = [r.run.run_id for r in self.state.runs if r.status == "failed"]
        done = len(self.state.done)
        if done == len(self.state.runs):
            shutil.rmtree(self.folder / REPLACED_FOLDER, ignore_errors=True)
        self.progress.update(now=reason, runs_done=done)
        return CampaignOutcome(
            self.folder, done, len(self.state.runs), failed, map_path, reason, signal_name
        )

    @property
    def twins(self) -> TwinProcess | None:
        """The campaign's twins while it runs on them (tests read their plant's truth)."""
        return self._twins

    @contextlib.contextmanager
    def _twins_running(self) -> Iterator[None]:
        """The twins' process for the whole campaign, if its template runs on the twins."""
        if not self.template.uses_twins:
            yield
            return
        log_file = self.config.thermal.state_dir.expanduser() / TWINS_LOG
        with TwinProcess(self.template.twins_config, log_file=log_file) as twins:
            self._twins = twins
            try:
                yield
            finally:
                self._twins = None

    def request_stop(self, reason: str) -> None:
        """Stop at the next chance (between runs, or the running session cleanly)."""
        self._stop.request(reason)
        self._session_stop.set()

    def _raise_if_stopped(self) -> None:
        if self._stop.requested:
            raise CampaignStopped(self._stop.reason or "stopped", self._stop.signal_name)

    def _show_counts(self) -> None:
        cells_done, cells = self.state.cells_done()
        self.progress.update(
            runs_done=len(self.state.done),
            runs_total=len(self.state.runs),
            cells_done=cells_done,
            cells_total=cells,
        )

    def _estimate(self, resting: bool) -> None:
        budget = self._budget()
        steps = schedule(
            [r.run for r in self.state.to_do],
            self.config,
            self.speed,
            budget.available_on_s(),
            budget.rest_remaining_s() if resting else 0.0,
        )
        recording = self.config.recording.lead_in_s + self.config.recording.duration_s
        per_run = recording / self.speed + (
            sum(self._overheads) / len(self._overheads)
            if self._overheads
            else FIRST_OVERHEAD_GUESS_S
        )
        total, rests = time_left_s(steps, per_run)
        self.progress.update(
            time_left_s=total, rests_left_s=rests, estimated_at_monotonic=time.monotonic()
        )

    # -- leftovers of a stopped campaign ---------------------------------------------------

    def _settle_leftovers(self) -> None:
        """What an earlier process left: a complete recording of a run it did not mark done
        (classified now, not run again), a `.part` (recovered, kept as an attempt)."""
        for record in self.state.runs:
            if record.status == "done":
                continue
            path = self._session_path(record.run)
            part = part_path_for(path)
            if path.exists():
                if _completed(path):
                    self.progress.say(f"{record.run.run_id}: finished before the stop; kept")
                    self._classify(record, path)
                else:
                    self._set_aside(record, path, "recording stopped short")
            if part.exists():
                self._recover(record, part)
            if record.status == "running":
                record.status = "pending"
        save_state(self.state, self.folder)
        self._show_counts()

    def _attempt_path(self, record: RunRecord, suffix: str) -> Path:
        number = len(record.attempts) + 1
        return self.folder / RUNS_FOLDER / f"{record.run.run_id}.attempt-{number}{suffix}"

    def _set_aside(self, record: RunRecord, path: Path, why: str) -> None:
        target = self._attempt_path(record, ".mcap")
        path.rename(target)
        record.attempts.append({"session": self._relative(target), "outcome": why})

    def _recover(self, record: RunRecord, part: Path) -> None:
        from rig.recording import recover_session
        from rig.recording.recover import RecoveryError

        target = self._attempt_path(record, ".mcap")
        try:
            report = recover_session(part, target)
        except RecoveryError as error:  # nothing readable: keep the bytes, say so
            kept = self._attempt_path(record, ".mcap.part")
            part.rename(kept)
            record.attempts.append({"session": self._relative(kept), "outcome": str(error)})
            return
        part.unlink()
        record.attempts.append(
            {
                "session": self._relative(target),
                "outcome": f"interrupted; recovered {sum(report.messages.values())} messages",
            }
        )
        self.progress.say(f"{record.run.run_id}: recovered the interrupted recording as {target}")

    # -- one run ---------------------------------------------------------------------------

    def _session_path(self, run: Run) -> Path:
        return self.folder / RUNS_FOLDER / f"{run.run_id}.mcap"

    def _relative(self, path: Path) -> str:
        return str(path.relative_to(self.folder))

    def _run(self, record: RunRecord) -> None:
        run = record.run
        while True:
            self._rest_if_needed()
            supply = self._set_supply(run)
            self._raise_if_stopped()
            started = time.monotonic()
            record.started_unix = time.time()
            try:
                result = self._session(record, supply)
            except ThermalBudgetError as error:  # another user of the solenoid heated it
                record.status = "pending"
                save_state(self.state, self.folder)
                self.progress.say(f"{run.run_id}: {error}; resting first")
                continue
            break
        self._after(record, result)
        record.wall_s = time.monotonic() - started
        if record.status == "done":
            recording = self.config.recording.lead_in_s + self.config.recording.duration_s
            self._overheads.append(max(0.0, record.wall_s - recording / self.speed))
        save_state(self.state, self.folder)

    def _budget(self) -> ThermalBudget:
        """The solenoid's budget as the sessions left it (read, never written here)."""
        return ThermalBudget(
            self._thermal(), thermal_label(self.template), duty=self.config.grid.duty
        )

    def _thermal(self) -> ThermalConfig:
        # A run must never meet the budget's end mid-recording: rests are planned between runs.
        return self.config.thermal.model_copy(update={"on_exhausted": "stop"})

    def _rest_if_needed(self) -> None:
        need = run_on_time_s(self.config, self.speed)
        budget = self._budget()
        if budget.available_on_s() >= need:
            self._estimate(resting=False)
            return
        rest = budget.rest_remaining_s()
        self.state.rests.append({"start_unix": time.time(), "seconds": rest})
        save_state(self.state, self.folder)
        self.progress.update(
            now="resting (thermal budget, output off)",
            rest_until_monotonic=time.monotonic() + rest,
            recording_until_monotonic=None,
        )
        self._estimate(resting=True)
        while self._budget().rest_remaining_s() > 0:
            self._raise_if_stopped()
            time.sleep(POLL_S)
        self.progress.update(rest_until_monotonic=None)
        self._estimate(resting=False)

    def _set_supply(self, run: Run) -> dict[str, Any] | None:
        """The voltage: on the supply twin, or by hand (prompted when it changes)."""
        if self.config.supply.kind == "programmable":
            assert self._twins is not None  # _check_template: only the twins have one
            twin_supply: SupplyVoltage = self._twins.supply
            reported = twin_supply.set_voltage(run.voltage_v)
            return _supply_record(twin_supply, run.voltage_v, reported)
        if self._variac is None:
            self._variac = VariacSupply(self._answers, self.progress.say)
        if self._variac_at != run.voltage_v:
            self.progress.update(now=f"waiting for the variac at {run.voltage_v:g} V")
            with self.progress.paused():
                reported = self._variac.set_voltage(run.voltage_v)
            self._variac_at = run.voltage_v
            if abs(reported - run.voltage_v) > 0.05 * run.voltage_v:
                self.progress.say(
                    f"[yellow]the variac reads {reported:g} V, not {run.voltage_v:g} V; recorded[/]"
                )
        return _supply_record(self._variac, run.voltage_v, self._variac.voltage())

    def _session_config(self, run: Run, path: Path) -> SessionConfig:
        config = self.config
        update: dict[str, Any] = {
            "name": f"{config.name}-{run.run_id}",
            "operator": config.operator or self.template.operator,
            "notes": (
                f"campaign {config.name}, run {run.run_id}: {run.frequency_hz:g} Hz, "
                f"{run.voltage_v:g} V, flick {run.flick_rad_s:g} rad/s, repeat {run.repeat}. "
                f"{config.notes}"
            ).strip(),
            "waveform": config.grid.waveform(run.frequency_hz),
            "duration_s": config.recording.duration_s,
            "lead_in_s": config.recording.lead_in_s,
            "output": path,
            "thermal": self._thermal(),
        }
        session = self.template.model_copy(update=update)
        if self._twins is None:
            return session
        # The campaign's twins, addressed by their ports at their speed.
        twins = self._twins
        addresses = TwinAddresses(twins.encoder_port, twins.laser_port, twins.awg_resource)
        session = with_twin_addresses(session, addresses, self.template.twins_config)
        return session.model_copy(update={"twins": None, "time_scale": self.speed})

    def _session(self, record: RunRecord, supply: dict[str, Any] | None) -> SessionResult:
        run = record.run
        path = self._session_path(run)
        config = self._session_config(run, path)
        flicks_from = self._plant_at_rest(run)
        record.status, record.session = "running", self._relative(path)
        save_state(self.state, self.folder)
        log = (self.folder / RUNS_FOLDER / f"{run.run_id}.log").open("a", encoding="utf-8")
        ended = threading.Event()
        metadata = {
            "campaign": self.config.name,
            "campaign_run": run.run_id,
            "frequency_hz": f"{run.frequency_hz:g}",
            "flick_rad_s": f"{run.flick_rad_s:g}",
            "subtended_angle_deg": f"{self.angle_deg:g}",
        }
        if supply is not None:
            metadata["supply_voltage_v"] = repr(supply["reported_v"])
            metadata["supply_set_by"] = supply["identity"]
        if self._twins is not None:  # addressed by ports, the session cannot tell
            metadata["simulated"] = "true"

        runner = SessionRunner(
            config,
            console=Console(file=log, width=100, force_terminal=False),
            live=False,
            marks=io.StringIO(""),
            stop=self._session_stop,
            metadata=metadata,
        )
        recording_s = (config.lead_in_s + config.duration_s) / self.speed
        self.progress.update(
            now=f"run {run.run_id}",
            recording_until_monotonic=time.monotonic() + recording_s + 2.0,
        )
        flicker = threading.Thread(
            target=self._flick, args=(runner, run, flicks_from, ended), daemon=True
        )
        flicker.start()
        if self._on_session is not None:
            self._on_session(runner, run)
        try:
            with _stderr_into(log):
                return runner.run()
        except StopRequested as error:  # stopped before it recorded: nothing to keep
            record.status = "pending"
            save_state(self.state, self.folder)
            raise CampaignStopped(str(error), runner.stop_signal) from error
        except (ThermalBudgetError, SessionLockedError, FileExistsError):
            raise
        except Exception as error:  # an instrument failed during set-up: a failed run
            return SessionResult(
                path=path,
                stop_reason=f"set-up failed: {error}",
                completed=False,
                faults=[f"set-up failed: {error}"],
            )
        finally:
            ended.set()
            flicker.join(timeout=2.0)
            record.supply = supply
            log.close()

    def _plant_at_rest(self, run: Run) -> float:
        """On the twins, their plant back at rest with this run's flick, at exactly that plant
        time after the output goes on (with 0, at the forcing's first edge, as the sweep
        flicks); returns the plant time from which it is so (0 off the twins)."""
        if self._twins is None:
            return 0.0
        flick = Flick(
            after_output_on_s=self.config.flick.after_output_on_s, dtheta_dot_rad_s=run.flick_rad_s
        )
        return float(self._twins.plant.reset([flick]))

    def _flick(
        self, runner: SessionRunner, run: Run, flicks_from: float, ended: threading.Event
    ) -> None:
        """On the twins the plant flicks `after_output_on_s` after its drive goes on (set by
        `_plant_at_rest`); on the rig the operator is asked then. Either way an event in the
        recording says when."""
        while not runner.status.output_on:
            if ended.wait(0.005):
                return
        twins = self._twins
        if twins is not None:
            # Scheduled once the plant's drive is on; the earlier runs' flicks are before.
            while not (kicks := [k for k in twins.plant.kicks() if k[0] >= flicks_from]):
                if ended.wait(0.005):
                    return
            at = kicks[0][0]
            assert runner.clock is not None  # the output is on: the session has its clock
            at_ns = int(runner.clock.from_monotonic(np.array([twins.clock.monotonic_ns_of(at)]))[0])
            runner.record_event(
                "flick",
                {"rad_s": run.flick_rad_s, "applied_by": "twin", "plant_time_s": at},
                time_ns=at_ns,
            )
            return
        if ended.wait(self.config.flick.after_output_on_s / self.speed):
            return
        prompt = flick_prompt(run.flick_rad_s)
        self.progress.say(f"[bold magenta]{prompt}[/]")
        runner.record_event("flick_prompt", {"rad_s": run.flick_rad_s, "prompt": prompt})

    def _after(self, record: RunRecord, result: SessionResult) -> None:
        run = record.run
        if result.signal_name is not None or self._stop.requested:
            # Stopped by Ctrl-C, SIGTERM or the caller: the recording is kept as an attempt, and
            # the run is run again later.
            if result.path.exists():
                self._set_aside(record, result.path, result.stop_reason)
            record.status = "pending"
            save_state(self.state, self.folder)
            raise CampaignStopped(result.stop_reason, result.signal_name)
        if result.completed and not result.faults:
            self._classify(record, result.path)
            self._failures_in_a_row = 0
        else:
            why = "; ".join(result.faults) or result.stop_reason
            if result.path.exists():
                self._set_aside(record, result.path, why)
            else:
                record.attempts.append({"session": "", "outcome": why})
            record.status = "failed"
            save_state(self.state, self.folder)
            self.progress.say(f"[bold red]{run.run_id} failed:[/] {why}")
            self.progress.update(last_run=f"{run.run_id}: failed")
            self._failures_in_a_row += 1
            if self._failures_in_a_row >= FAILURES_IN_A_ROW:
                raise CampaignStopped(
                    f"stopped: {FAILURES_IN_A_ROW} runs in a row failed (last: {why})"
                )
        write_results(self.state, self.angle_deg, self.folder, figures=False)
        self._show_counts()

    def _classify(self, record: RunRecord, path: Path) -> None:
        run = record.run
        try:
            record.result = classify_recording(path, run.frequency_hz)
        except ValueError as error:  # too short or no angle: a run with no verdict
            record.result = {
                "regime": "unclassified",
                "kind": "unreadable",
                "reason": str(error),
                "orbit": None,
                "rotation_rate_rev_per_s": None,
                "rev_per_forcing_period": None,
            }
        record.status, record.session = "done", self._relative(path)
        save_state(self.state, self.folder)
        self.progress.update(last_run=f"{run.run_id}: {regime_text(record.result)}")


def terminal_console() -> Console:
    """A console on the terminal that stays there while a run's chatter (the drivers' warnings,
    the guardian's log, the session's status lines) goes to that run's log."""
    try:
        terminal = os.fdopen(os.dup(sys.stderr.fileno()), "w", buffering=1, encoding="utf-8")
    except (AttributeError, OSError, ValueError):  # no real stderr (a captured one)
        return Console(stderr=True)
    return Console(file=terminal)


@contextlib.contextmanager
def _stderr_into(log: IO[str]) -> Iterator[None]:
    """File descriptor 2 into `log` for a session, so that what the session's parts write
    to stderr (the guardian process too) is kept with the run, not over the progress view."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stderr: nothing to redirect
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    os.dup2(log.fileno(), fd)
    try:
        yield
    finally:
        sys.stderr.flush()
        log.flush()
        os.dup2(saved, fd)
        os.close(saved)


def _supply_record(supply: SupplyVoltage, requested: float, reported: float) -> dict[str, Any]:
    return {
        "identity": supply.identify(),
        "requested_v": requested,
        "reported_v": reported,
        "set_unix": time.time(),
    }


def _completed(path: Path) -> bool:
    """Whether a finished recording ran its full duration without a fault."""
    try:
        events = read_session(path).events
    except Exception:  # unreadable: it did not finish as a run
        return False
    ends = [event for event in events if event.kind == "session_end"]
    faults = [event for event in events if event.kind == "fault"]
    return bool(ends) and bool(ends[-1].detail.get("completed")) and not faults
