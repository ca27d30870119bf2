"""`rig waveform`: summary, point file, preview, memory refusal."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

from rig.cli import app
from rig.commands import waveform as command
from rig.waveforms import DEFAULT_MEMORY_POINTS, format_points, square, stochastic


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, ["waveform", *args], env={"COLUMNS": "200"})
    return result.exit_code, result.stdout, result.stderr


def field(output: str, name: str) -> str:
    match = re.search(rf"^{name}\s+(.+)$", output, re.MULTILINE)
    assert match, f"no {name!r} line in:\n{output}"
    return match.group(1)


def test_summary_of_a_square_wave() -> None:
    code, out, _ = run("square:4,duty=0.3")
    assert code == 0
    assert field(out, "points") == "10 (memory 2048)"
    assert field(out, "point rate") == "40 points/s"
    assert field(out, "period") == "0.25 s"
    assert field(out, "duty") == "0.3"
    assert field(out, "edges per second") == "8"
    assert field(out, "waveform") == square(4.0, 0.3).label


def test_writes_the_point_file_and_a_preview(tmp_path: Path) -> None:
    points, picture = tmp_path / "w.txt", tmp_path / "w.png"
    code, _, err = run(
        "stochastic:seed=3,points=500", "--write-points", str(points), "--preview", str(picture)
    )
    assert code == 0, err
    assert points.read_text() == format_points(stochastic(500, seed=3))
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert picture.stat().st_size > 5000
    assert "wrote 500 points" in err


def test_refuses_a_waveform_larger_than_the_memory(tmp_path: Path) -> None:
    points = tmp_path / "w.txt"
    code, _, err = run("stochastic:points=2100", "--write-points", str(points))
    assert code == 2
    assert "2100 points but the generator memory holds 2048" in " ".join(err.split())
    assert not points.exists()
    code, _, err = run("stochastic:points=2100", "--memory", "2096")
    assert code == 2 and "memory holds 2096" in " ".join(err.split())
    code, out, _ = run("stochastic:points=2096", "--memory", "2096")
    assert code == 0
    assert field(out, "points") == "2096 (memory 2096)"


def test_bad_spec_is_a_clean_error() -> None:
    code, out, err = run("square:4,duty=2")
    assert code == 2
    assert "duty" in err and "Traceback" not in out + err


def test_help_documents_every_kind_and_the_default_memory() -> None:
    assert command._DEFAULT_MEMORY == DEFAULT_MEMORY_POINTS
    code, out, _ = run("--help")
    assert code == 0
    text = " ".join(out.split())
    for kind in (
        "square:FREQ",
        "stochastic",
        "random-intervals",
        "chaotic",
        "file:PATH@RATE",
        "thesis[@RATE]",
        "KIND[:ARGS][@RATE]",
    ):
        assert kind in text
