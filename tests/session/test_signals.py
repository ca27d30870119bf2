"""`rig run` as a subprocess, stopped mid-session by SIGINT, SIGTERM and SIGKILL. Here the
twins run in this process, so their generator's output state and truth are checked after the
runner is gone. Every way out leaves the output off; SIGINT and SIGTERM finish the file; after
SIGKILL the guardian switches the output off within 2 s and `recover_session` makes a valid
file of the rest, losing at most the last second. No sample before the stop is lost or
duplicated. Last, SIGKILL of `rig run` on a twin session config ("twin" addresses): its
twins' process outlives it, the guardian switches their generator off within 2 s, and then
every process the session started ends by itself."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rig.recording import read_session, recover_session
from rig.recording.writer import part_path_for
from rig.session.runner import TWINS_LOG
from sim_devices.config import load_twins_config
from sim_devices.twin_process import output_changes
from sim_devices.twin_rig import TwinRig
from tests.session.session_helpers import (
    assert_encoder_matches_truth,
    assert_laser_matches_truth,
    session_toml,
    twins_toml,
    write_session,
)

SPEED = 2.0
RUN = [sys.executable, "-c", "from rig.cli import main; main()", "run", "--no-live"]


@pytest.fixture
def twins(tmp_path: Path) -> Iterator[TwinRig]:
    (tmp_path / "twins.toml").write_text(twins_toml(SPEED))
    with TwinRig(load_twins_config(tmp_path / "twins.toml")) as rig:
        yield rig


def start_runner(tmp_path: Path, twins: TwinRig) -> subprocess.Popen[str]:
    config = tmp_path / "session.toml"
    config.write_text(
        session_toml(
            tmp_path,
            duration_s=120.0,
            encoder=twins.encoder_port,
            laser=twins.laser_port,
            generator=twins.awg_resource,
            twins=False,
            top=f"time_scale = {SPEED}  # the twins run {SPEED} times as fast as real time",
        )
    )
    return subprocess.Popen(
        [*RUN, "--config", str(config)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )


def wait_recording(runner: subprocess.Popen[str], twins: TwinRig) -> None:
    """Until the output has been on for a while, then type a mark."""
    deadline = time.monotonic() + 60
    while not twins.awg.snapshot().active.output_on:
        assert runner.poll() is None, runner.communicate()
        assert time.monotonic() < deadline, "the runner never switched the output on"
        time.sleep(0.02)
    time.sleep(1.0)
    assert runner.stdin is not None
    runner.stdin.write("flick by hand\n")
    runner.stdin.flush()
    time.sleep(1.2)  # past the next flush of the recording


def check_data(path: Path, twins: TwinRig) -> None:
    data = read_session(path)
    truth = twins.truth()
    assert assert_encoder_matches_truth(data, truth) > 0
    assert assert_laser_matches_truth(data, truth.laser) > 0
    assert [e.detail["text"] for e in data.events if e.kind == "mark"] == ["flick by hand"]


@pytest.mark.parametrize(("signum", "exit_code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_cleanly(
    tmp_path: Path, twins: TwinRig, signum: signal.Signals, exit_code: int
) -> None:
    runner = start_runner(tmp_path, twins)
    wait_recording(runner, twins)
    runner.send_signal(signum)
    out, err = runner.communicate(timeout=60)
    assert runner.returncode == exit_code, err
    assert not twins.awg.snapshot().active.output_on
    path = Path(out.strip().splitlines()[-1])
    assert path.is_file() and not part_path_for(path).exists()
    assert "confirmed by the relay signal" in err
    data = read_session(path)
    assert next(e for e in data.events if e.kind == "session_end").detail["reason"] == (
        f"stopped by {signum.name}"
    )
    check_data(path, twins)


def test_sigkill_guardian_switches_off_and_the_rest_is_recovered(
    tmp_path: Path, twins: TwinRig
) -> None:
    runner = start_runner(tmp_path, twins)
    wait_recording(runner, twins)
    killed_plant_s = twins.now()
    killed = time.monotonic()
    runner.kill()
    while twins.awg.snapshot().active.output_on:
        assert time.monotonic() - killed < 2.0, "output still on 2 s after SIGKILL"
        time.sleep(0.005)
    runner.communicate(timeout=10)
    log = (tmp_path / "state" / "guardian.log").read_text()
    assert "runner gone" in log
    guardian_pid = int(re.findall(r"guardian\[(\d+)\]", log)[-1])
    deadline = time.monotonic() + 10
    while Path(f"/proc/{guardian_pid}").exists():  # it exits once the output is off
        assert time.monotonic() < deadline, "the guardian did not exit"
        time.sleep(0.05)

    part = part_path_for(tmp_path / "session.mcap")
    assert part.is_file() and not (tmp_path / "session.mcap").exists()
    report = recover_session(part)
    check_data(report.output, twins)
    data = read_session(report.output)
    truth = twins.truth()
    boot = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    sent_ms = (truth.encoder["device_time_s"][boot] * 1000).round()
    last = int((sent_ms == round(data.angle.device_time[-1] * 1000)).argmax())
    last_plant_s = truth.encoder["t_sample"][boot][last]
    # At most the last second (of host time) before the kill is lost.
    assert (killed_plant_s - last_plant_s) / SPEED <= 1.0
    assert os.path.getsize(report.output) > 0


def processes_tagged(tag: str) -> list[int]:
    """Processes whose environment carries `tag` (all a runner started inherit it)."""
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if tag.encode() in environ.read_bytes().split(b"\0"):
                found.append(int(environ.parent.name))
        except OSError:
            pass  # ended meanwhile
    return found


def test_sigkill_on_twins_session_config_the_guardian_switches_their_generator_off(
    tmp_path: Path,
) -> None:
    config, _ = write_session(tmp_path, speed=SPEED, duration_s=120.0)
    twins_log = tmp_path / "state" / TWINS_LOG
    tag = f"RIG_TEST_SESSION={os.getpid()}-{time.monotonic_ns()}"
    name, value = tag.split("=")
    with (tmp_path / "out.txt").open("w") as out, (tmp_path / "err.txt").open("w") as err:
        runner = subprocess.Popen(
            [*RUN, "--config", str(config)],
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=err,
            cwd=tmp_path,
            env={**os.environ, name: value},
        )
    try:
        deadline = time.monotonic() + 90
        while not any(on for on, _ in output_changes(twins_log)):
            assert runner.poll() is None, (tmp_path / "err.txt").read_text()
            assert time.monotonic() < deadline, "the runner never switched the output on"
            time.sleep(0.05)
        time.sleep(1.0)
        killed_ns = time.monotonic_ns()
        runner.kill()
        runner.wait(10)
        while not (off := [ns for on, ns in output_changes(twins_log) if not on]):
            assert time.monotonic_ns() - killed_ns < 5e9, "the generator twin never went off"
            time.sleep(0.01)
        delay_s = (off[0] - killed_ns) * 1e-9
        assert 0 < delay_s < 2.0, f"output off {delay_s:.3f} s after SIGKILL"
        # Then everything the session started ends by itself: the guardian, then the twins.
        deadline = time.monotonic() + 20
        while left := processes_tagged(tag):
            assert time.monotonic() < deadline, f"processes left behind: {left}"
            time.sleep(0.1)
    finally:
        for pid in processes_tagged(tag):  # a failed test must not leave them running either
            os.kill(pid, signal.SIGKILL)
    guardian_log = (tmp_path / "state" / "guardian.log").read_text()
    assert "output off (runner gone" in guardian_log
    assert "COULD NOT SWITCH" not in guardian_log
    # The runner warned of each unconfirmed command once for the session; the guardian not.
    err = (tmp_path / "err.txt").read_text()
    assert err.count("sending unconfirmed output_off 'O0'") == 1, err
    log = twins_log.read_text()
    assert "the owner is gone" in log
    assert log.rstrip().endswith("stopped")
