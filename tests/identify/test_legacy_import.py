"""The thesis's own capture formats, written by the twins (the Arduino sketch's text and the
ILD1700's raw bytes, each on its own clock): `rig import legacy` puts them on one clock and
reports the offset with its uncertainty; `rig identify` then finds effects the fit is not
told about, as on rig's own recordings.

One board throughout: its clock runs 1500 ppm fast. The driven capture with both files
measures that (against the laser's quartz); the board's Arduino-only free decay is imported
with the rate so measured, as a user would."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from click.testing import Result
from typer.testing import CliRunner

from rig.cli import app
from rig.config.rig import RigConfig
from rig.config.writing import rig_config_toml
from rig.identify import LIBRARY
from rig.recording import read_session
from rig.session_data import SessionData
from rig.waveforms import SwitchingWaveform, write_point_file
from tests.identify.legacy_files import LegacyTruth, imported_noise_rms, write_legacy_captures
from tests.identify.sessions import (
    FREE_DECAY_START,
    FREE_DECAY_TRUTH,
    FREE_VIBRATION_START,
    FREE_VIBRATION_TRUTH,
    POINT_RATE,
    assert_heldout_explained,
    assert_within,
    config_with,
    driven_truth,
    free_decay_initial,
    free_decay_truth,
    free_vibration_truth,
    switching,
)

DRIVEN_S, DRIVEN_VOLTS = 30.0, 7.0
DECAY_S, VIBRATION_S = 20.0, 15.0
# Values the library's probes and grids were not tuned on.
STRIBECK = {"drop": 6e-5, "velocity": 6.0}  # [N m], [rad/s]
SUPPORT_DRAG = {"coefficient": 3.0}  # [N s²/m²]
RELEASE_HIGH = np.array([0.006, 0.0, 0.0, 0.0, 0.0])  # the support let go 6 mm up


def _cli(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def _rig_file(directory: Path, config: RigConfig) -> Path:
    path = directory / "rig.toml"
    path.write_text(rig_config_toml(config, "a test rig"), encoding="utf-8")
    return path


def _heldout(document: dict) -> list[tuple[float, float]]:
    return [(w["t0"], w["t1"]) for w in document["windows"]["intervals"] if w["heldout"]]


def _identified(session: Path, experiment: str, rig: Path, report: Path) -> dict:
    result = _cli("identify", session, "--experiment", experiment, "--rig", rig, "--report", report)
    assert result.exit_code == 0, result.output
    return json.loads((report / "report.json").read_text())


@dataclass
class DrivenCapture:
    truth: LegacyTruth
    waveform: SwitchingWaveform
    session: SessionData
    output: str

    def note(self, key: str) -> dict:
        return json.loads(self.session.metadata[f"import_{key}"])


@pytest.fixture(scope="module")
def driven(tmp_path_factory: pytest.TempPathFactory) -> DrivenCapture:
    """A driven run captured with both files and the generator's point file, imported."""
    directory = tmp_path_factory.mktemp("driven")
    wave = switching(DRIVEN_S, seed=61)
    model = driven_truth().with_values({"supply.voltage": DRIVEN_VOLTS})
    truth = write_legacy_captures(model, wave, DRIVEN_S, directory, seed=61, flick=5.0)
    write_point_file(directory / "wave.txt", wave)
    session = directory / "driven.mcap"
    result = _cli(
        "import",
        "legacy",
        "--arduino",
        truth.arduino,
        "--laser",
        truth.laser,
        "--waveform",
        directory / "wave.txt",
        "--point-rate",
        POINT_RATE,
        "--rig",
        _rig_file(directory, config_with()),
        "--relay",
        "ideal",  # the twins' relay, as the user of a rig knows it
        "-o",
        session,
    )
    assert result.exit_code == 0, result.output
    return DrivenCapture(truth, wave, read_session(session), result.output)


def test_offset_between_the_captures_is_found_within_its_uncertainty(driven: DrivenCapture) -> None:
    alignment, truth = driven.note("alignment"), driven.truth
    true_offset = truth.offset_s + 1e-6 * truth.rate_ppm * alignment["reference_time_s"]
    error = alignment["offset_s"] - true_offset
    assert abs(error) <= 3 * alignment["offset_stderr_s"], (error, alignment)
    assert alignment["offset_stderr_s"] < 1e-3  # useful: well under a mains half period
    assert abs(alignment["rate_ppm"] - truth.rate_ppm) <= 3 * alignment["rate_stderr_ppm"]
    assert alignment["ambiguous_period_s"] == 0.0
    assert "offset between the captures" in driven.output
    # The pull builds up over the circuit's L/R at a closing, so that step comes later.
    assert alignment["closing_lag_s"] > 3 * alignment["closing_lag_stderr_s"]


def test_rest_angle_is_estimated_within_its_uncertainty(driven: DrivenCapture) -> None:
    rest = float(driven.session.metadata["import_angle_rest_rad"])
    stderr = float(driven.session.metadata["import_angle_rest_stderr_rad"])
    assert abs(rest - driven.truth.angle_rest_rad) <= 3 * stderr
    assert stderr < np.radians(5.0)


def test_waveform_edges_land_where_the_relay_switched(driven: DrivenCapture) -> None:
    """The point file's exact edges, placed through the alignment, against the true edges
    on the session's clock (the laser's): each within the alignment's uncertainty at its
    time (the offset's, and the rate's times the distance from the reference)."""
    session, truth = driven.session, driven.truth
    assert session.metadata["switching_edges"] == "exact"
    assert session.switching is not None and session.displacement is not None
    start = session.displacement.device_time[0] - session.displacement.time[0]
    placed = session.switching.time[1:][np.diff(session.switching.level.astype(int)) != 0]
    times, _ = driven.waveform.edges(DRIVEN_S)
    true_edges = truth.laser_time(times[1:]) - start
    inside = (true_edges > placed[0] - 0.05) & (true_edges < placed[-1] + 0.05)
    assert inside.sum() == len(placed)
    error = placed - true_edges[inside]
    alignment = driven.note("alignment")
    arduino_time = placed + start - alignment["offset_s"]
    stderr = np.hypot(
        alignment["offset_stderr_s"],
        1e-6 * alignment["rate_stderr_ppm"] * (arduino_time - alignment["reference_time_s"]),
    )
    assert np.all(np.abs(error) <= 3 * stderr), np.max(np.abs(error) / stderr)


def test_undeclared_friction_is_found_on_an_arduino_free_decay(
    driven: DrivenCapture, tmp_path: Path
) -> None:
    """The same board's Arduino-only free decay (support clamped), with a Stribeck friction
    the fit is not told about; the board's clock rate as the driven capture measured it."""
    truth_model = LIBRARY["stribeck_theta"].apply(free_decay_truth(config_with()), STRIBECK)
    initial = free_decay_initial(truth_model)
    truth = write_legacy_captures(truth_model, None, DECAY_S, tmp_path, seed=62, initial=initial)
    rig = _rig_file(tmp_path, config_with(friction=FREE_DECAY_START))
    session = tmp_path / "decay.mcap"
    clock = driven.note("arduino_clock_ppm")
    imported = _cli(
        "import",
        "legacy",
        "--arduino",
        truth.arduino,
        "--arduino-clock-ppm",
        clock,
        "--rig",
        rig,
        "-o",
        session,
    )
    assert imported.exit_code == 0, imported.output
    data = read_session(session)
    rest = float(data.metadata["import_angle_rest_rad"])
    assert abs(rest - truth.angle_rest_rad) <= 3 * float(
        data.metadata["import_angle_rest_stderr_rad"]
    )

    document = _identified(session, "free-decay", rig, tmp_path / "report")
    assert [e["name"] for e in document["effects_added"]] == ["stribeck_theta"]
    assert document["effects_added"][0]["category"] == "friction"
    noise = imported_noise_rms(
        truth_model, data, "angle", DECAY_S, initial=initial, within=_heldout(document)
    )
    assert_heldout_explained(document, "angle_rms_rad", noise)
    assert_within(
        document, {**FREE_DECAY_TRUTH, **{f"stribeck_theta.{k}": v for k, v in STRIBECK.items()}}
    )


def test_undeclared_support_drag_is_found_on_a_laser_free_vibration(tmp_path: Path) -> None:
    """A laser-only capture of the support's free vibration (pendulums removed) with a
    quadratic damping the fit is not told about; the laser's zero left to the import."""
    truth_model = LIBRARY["drag_y"].apply(free_vibration_truth(config_with()), SUPPORT_DRAG)
    truth = write_legacy_captures(
        truth_model, None, VIBRATION_S, tmp_path, seed=63, initial=RELEASE_HIGH
    )
    rig = _rig_file(
        tmp_path, config_with(support={"stiffness": 290.0}, friction=FREE_VIBRATION_START)
    )
    session = tmp_path / "vibration.mcap"
    imported = _cli("import", "legacy", "--laser", truth.laser, "--rig", rig, "-o", session)
    assert imported.exit_code == 0, imported.output
    data = read_session(session)

    document = _identified(session, "free-vibration", rig, tmp_path / "report")
    assert [e["name"] for e in document["effects_added"]] == ["drag_y"]
    assert document["effects_added"][0]["category"] == "friction"
    noise = imported_noise_rms(
        truth_model,
        data,
        "displacement",
        VIBRATION_S,
        initial=RELEASE_HIGH,
        within=_heldout(document),
    )
    assert_heldout_explained(document, "displacement_rms_m", noise)
    assert_within(
        document, {**FREE_VIBRATION_TRUTH, **{f"drag_y.{k}": v for k, v in SUPPORT_DRAG.items()}}
    )


def _one_error(result: Result, fragment: str) -> None:
    """Exit code 2 and one message (the console may wrap it over lines; compared without
    white space), no traceback."""
    assert result.exit_code == 2, result.output
    text = "".join(result.output.split())
    assert text.startswith("error:") and text.count("error:") == 1, result.output
    assert "".join(fragment.split()) in text, result.output
    assert "Traceback" not in result.output


def test_command_errors_are_one_clear_line(tmp_path: Path) -> None:
    rig = _rig_file(tmp_path, config_with())
    out = tmp_path / "out.mcap"
    _one_error(
        _cli("import", "legacy", "--arduino", tmp_path / "missing.txt", "--rig", rig, "-o", out),
        "missing.txt: no such file",
    )
    garbage = tmp_path / "garbage.txt"
    garbage.write_bytes(b"\r\n".join(b"not a line of the sketch %d" % k for k in range(50)))
    _one_error(
        _cli("import", "legacy", "--arduino", garbage, "--rig", rig, "-o", out),
        "fewer than 10 good lines",
    )
    _one_error(
        _cli("import", "legacy", "--laser", garbage, "--rig", rig, "-o", out),
        "fewer than 10 laser values",
    )
    _one_error(
        _cli(
            "import", "legacy", "--arduino", garbage, "--waveform", garbage, "--rig", rig, "-o", out
        ),
        "--waveform needs --point-rate",
    )
    _one_error(_cli("import", "legacy", "--rig", rig, "-o", out), "give the Arduino text")
    assert not out.exists()
