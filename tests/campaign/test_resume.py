"""`rig campaign` as a subprocess, SIGKILLed in the middle of a run and resumed with
`--resume`: it ends with exactly the planned runs (none repeated, none missing), the cut run's
`.mcap.part` recovered and kept as an attempt, and the output off from shortly after the kill
until the resumed campaign's next run switches it on, as the generator twin saw it.

The twins run in this process (the campaign addresses them by their ports, with a time scale),
so they outlive the killed campaign and their generator's output is watched throughout. With
ports instead of in-process twins the campaign takes them for the rig: the operator is asked
for the variac (answered here through stdin) and prompted to flick."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rig.campaign.plan import Run
from rig.recording import read_session
from sim_devices.config import load_twins_config
from sim_devices.twin_rig import TwinRig
from tests.campaign.campaign_helpers import campaign_toml
from tests.session.session_helpers import session_toml, twins_toml

SPEED = 4.0
CAMPAIGN = [sys.executable, "-c", "from rig.cli import main; main()", "campaign", "--no-live"]
ANSWERS = "\n" * 20  # Enter at every variac prompt: "set as asked"


@pytest.fixture
def twins(tmp_path: Path) -> Iterator[TwinRig]:
    (tmp_path / "twins.toml").write_text(twins_toml(SPEED))
    with TwinRig(load_twins_config(tmp_path / "twins.toml")) as rig:
        yield rig


class OutputWatch:
    """The generator twin's output level, sampled every few milliseconds on a thread."""

    def __init__(self, twins: TwinRig) -> None:
        self.twins = twins
        self.samples: list[tuple[float, bool]] = []  # (monotonic s, output on)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.003):
            self.samples.append((time.monotonic(), self.twins.awg.snapshot().active.output_on))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def on_stretches(self) -> list[tuple[float, float]]:
        stretches, since = [], None
        for at, on in self.samples:
            if on and since is None:
                since = at
            elif not on and since is not None:
                stretches.append((since, at))
                since = None
        assert since is None, "the output was left on"
        return stretches


def start(tmp_path: Path, *arguments: str) -> subprocess.Popen[str]:
    process = subprocess.Popen(
        [*CAMPAIGN, *arguments],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    assert process.stdin is not None
    process.stdin.write(ANSWERS)
    process.stdin.flush()
    return process


def state(folder: Path) -> dict:
    return json.loads((folder / "campaign.json").read_text())


def test_sigkill_midway_then_resume_gives_every_run_once(tmp_path: Path, twins: TwinRig) -> None:
    template = session_toml(
        tmp_path,
        encoder=twins.encoder_port,
        laser=twins.laser_port,
        generator=twins.awg_resource,
        twins=False,
        top=f"time_scale = {SPEED}",
    )
    # The laser at 625 Hz: the runs need the angle, and this process serves the twins.
    laser = f'[laser]\nport = "{twins.laser_port}"\n'
    (tmp_path / "session.toml").write_text(
        template.replace(laser, laser + "measuring_rate_hz = 625\n")
    )
    assert "measuring_rate_hz" in (tmp_path / "session.toml").read_text()
    (tmp_path / "campaign.toml").write_text(
        campaign_toml(
            frequencies="4.0",
            voltages="14.0",
            flicks="15.0, 35.0",
            duration_s=6.0,
            supply="variac",
            state_dir=tmp_path / "state",
        )
    )
    folder = tmp_path / "out"
    watch = OutputWatch(twins)
    first = start(tmp_path, "--config", "campaign.toml", "--out", str(folder))
    # Kill it while the second (last) run records: its output on for half a second.
    deadline = time.monotonic() + 120
    while not (
        (folder / "campaign.json").exists()
        and state(folder)["runs"][1]["status"] == "running"
        and twins.awg.snapshot().active.output_on
    ):
        assert first.poll() is None, first.communicate()
        assert time.monotonic() < deadline, "the campaign never reached its second run"
        time.sleep(0.01)
    time.sleep(0.5)
    killed = time.monotonic()
    first.kill()
    first.communicate(timeout=10)
    assert first.returncode == -9
    while twins.awg.snapshot().active.output_on:
        assert time.monotonic() - killed < 2.0, "output still on 2 s after SIGKILL"
        time.sleep(0.005)
    time.sleep(1.0)  # stopped a while: the output must stay off
    resumed_at = time.monotonic()
    print(f"killed {killed - watch.samples[0][0]:.1f} s after the start")
    second = start(tmp_path, "--resume", str(folder))
    out, err = second.communicate(timeout=180)
    watch.stop()
    assert second.returncode == 0, err
    print(f"resumed campaign {time.monotonic() - resumed_at:.1f} s")

    saved = state(folder)
    planned = [Run(**r["run"]).run_id for r in saved["runs"]]
    assert [r["status"] for r in saved["runs"]] == ["done"] * 2
    # Exactly the planned runs, each recorded once, none repeated: one recording per run, and
    # the generator switched on once per run plus once for the run the kill cut short.
    recorded = sorted(
        read_session(path).metadata["campaign_run"]
        for path in (folder / "runs").glob("r*.mcap")
        if ".attempt-" not in path.name
    )
    assert recorded == sorted(planned)
    cut = saved["runs"][1]
    assert [a["outcome"].split(";")[0] for a in cut["attempts"]] == ["interrupted"]
    attempt = read_session(folder / cut["attempts"][0]["session"])
    assert attempt.metadata["campaign_run"] == planned[1]
    assert not list((folder / "runs").glob("*.part"))
    for record in saved["runs"]:
        if record is not cut:
            assert record["attempts"] == []
    stretches = watch.on_stretches()
    assert len(stretches) == 3
    # The output was off from within 2 s of the kill until the resumed campaign's first run.
    killed_stretch = next(s for s in stretches if s[0] < killed <= s[1])
    assert killed_stretch[1] - killed < 2.0
    print(f"output off {killed_stretch[1] - killed:.3f} s after SIGKILL")
    assert not [s for s in stretches if killed_stretch[1] < s[0] < resumed_at]
    # Each on-stretch is one run's recording (6 s at 4× is 1.5 s), never two runs' worth.
    for on, off in stretches:
        assert off - on < 2 * 6.0 / SPEED
    # Rig-style runs: the variac asked for once per process, the flick prompted in each run.
    assert "Set the variac to 14 V" in err
    for path in (folder / "runs").glob("r*.mcap"):
        kinds = [e.kind for e in read_session(path).events]
        assert "flick_prompt" in kinds or ".attempt-" in path.name
    assert out.strip().endswith("regime-map.csv")
