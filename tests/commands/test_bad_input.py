"""Every command, through the real CLI, given an empty, a truncated or a missing input file, or
an output that already exists: one line naming the problem and exit 2 (recover: its own
codes), never a traceback, and nothing overwritten without --force."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli import app
from tests.recording.test_round_trip import write_test_session

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
RIG = str(CONFIGS / "rig-45deg.toml")
POINTS = "L 1000,L 1000,L    0,L    0,\n"
CSV = "t,theta\n" + "".join(f"{0.01 * k:.2f},{0.1 * k:.1f}\n" for k in range(20))
PLAN = "frequencies_hz = [3.0, 4.0]\nvoltages_v = [14.0]\nflicks_rad_s = [5.0]\n"


@dataclass(frozen=True)
class Command:
    """How one command takes an input file of its kind (`arguments(input, out)`), what a good
    input of that kind holds, and the output it would write there (None: it writes none)."""

    name: str
    arguments: Callable[[Path, Path], list[str]]
    good: Callable[[Path], None]
    existing_output: Callable[[Path], Path] | None  # given `out`, a file an earlier run left


def _recording(path: Path) -> None:
    write_test_session(path, flush_interval_s=None)


def _text(content: str) -> Callable[[Path], None]:
    return lambda path: path.write_text(content, encoding="utf-8")


def _copy(source: Path) -> Callable[[Path], None]:
    return lambda path: path.write_bytes(source.read_bytes())


def _session_config(path: Path) -> None:
    """The twin session's config with its references made absolute, to stand elsewhere."""
    text = (CONFIGS / "session-twin-periodic.toml").read_text(encoding="utf-8")
    for name in ("rig-45deg.toml", "twins.toml"):
        text = text.replace(f'"{name}"', f'"{CONFIGS / name}"')
    path.write_text(text, encoding="utf-8")


def _campaign_config(path: Path) -> None:
    """The twin campaign's config with its session template made absolute."""
    name = "session-twin-campaign.toml"
    text = (CONFIGS / "campaign-twin.toml").read_text(encoding="utf-8")
    path.write_text(text.replace(f'"{name}"', f'"{CONFIGS / name}"'), encoding="utf-8")


def _inside(name: str) -> Callable[[Path], Path]:
    return lambda out: out / name


def _itself(out: Path) -> Path:
    return out


COMMANDS = [
    Command("info", lambda s, o: ["info", str(s)], _recording, None),
    Command("analyze", lambda s, o: ["analyze", str(s), "--out", str(o), "--no-lyapunov"],
            _recording, _inside("summary.json")),
    Command("export-csv", lambda s, o: ["export", str(s), "--format", "csv", "-o", str(o)],
            _recording, _inside("laser.csv")),
    Command("export-npz", lambda s, o: ["export", str(s), "--format", "npz", "-o", str(o)],
            _recording, _itself),
    Command("replay", lambda s, o: ["replay", str(s), "--speed", "0", "--no-live",
                                    "--to-analysis"],
            _recording, lambda out: out.parent / "input-analysis" / "summary.json"),
    Command("identify", lambda s, o: ["identify", str(s), "--experiment", "free-decay",
                                      "--report", str(o)], _recording, _inside("report.md")),
    Command("import-csv", lambda s, o: ["import", "csv", str(s), "-o", str(o), "--time-col", "t",
                                        "--angle-col", "theta"], _text(CSV), _itself),
    Command("import-legacy", lambda s, o: ["import", "legacy", "--arduino", str(s), "--rig", RIG,
                                           "-o", str(o)], _text("0 1 2 3 4\n"), _itself),
    Command("waveform", lambda s, o: ["waveform", f"file:{s}@24", "--preview", str(o)],
            _text(POINTS), _itself),
    Command("upload", lambda s, o: ["upload", f"file:{s}@24", "--check-only", "--preview",
                                    str(o)], _text(POINTS), _itself),
    Command("simulate", lambda s, o: ["simulate", "--config", str(s), "--duration", "0.1",
                                      "--out", str(o)],
            _copy(CONFIGS / "rig-45deg.toml"), _inside("summary.json")),
    Command("sweep", lambda s, o: ["sweep", "--plan", str(s), "--rig", RIG, "--out", str(o)],
            _text(PLAN), _inside("regime-map.csv")),
    Command("run", lambda s, o: ["run", "--config", str(s), "--out", str(o), "--state-dir",
                                 str(o.parent / "state"), "--no-live"],
            _session_config, _itself),
    Command("sim", lambda s, o: ["sim", "--config", str(s), "--endpoints", str(o),
                                 "--duration", "0"], _text("seed = 1\n"), _itself),
    Command("campaign", lambda s, o: ["campaign", "--config", str(s), "--out", str(o),
                                      "--no-live"], _campaign_config, _inside("campaign.json")),
]


def _truncated(command: Command, path: Path) -> None:
    """A good input cut short: a recording halfway, a text in the middle of a value."""
    command.good(path)
    data = path.read_bytes()
    if path.suffix == ".mcap":
        path.write_bytes(data[: len(data) // 2])
    elif path.suffix == ".toml":  # cut after a key's `=`: no value
        path.write_bytes(data[: data.index(b"=", len(data) // 2) + 1])
    else:  # cut inside the last entry: "0.002," or "L    0,L    0" → "L    0,L  "
        path.write_bytes(data.rstrip()[:-3])


def _input_name(command: Command) -> str:
    if command.name.startswith(("info", "analyze", "export", "replay", "identify")):
        return "input.mcap"
    if command.name in ("simulate", "sweep", "run", "sim", "campaign"):
        return "input.toml"
    return {"import-csv": "input.csv"}.get(command.name, "input.txt")


def _output(command: Command, folder: Path) -> Path:
    if command.name in ("import-csv", "import-legacy", "run"):
        return folder / "out.mcap"
    if command.name in ("waveform", "upload"):
        return folder / "out.png"
    return folder / ("out.json" if command.name == "sim" else "out")


def invoke(arguments: list[str]) -> tuple[int, str, str, BaseException | None]:
    result = CliRunner().invoke(app, arguments, env={"COLUMNS": "100"})
    return result.exit_code, result.stdout, result.stderr, result.exception


def assert_one_line_error(stderr: str, exception: BaseException | None, names: str) -> None:
    assert isinstance(exception, SystemExit), f"not a clean exit: {exception!r}\n{stderr}"
    assert "Traceback" not in stderr
    errors = [line for line in stderr.splitlines() if line.startswith(("error:", "refused:"))]
    assert len(errors) == 1, stderr
    assert names in errors[0], stderr


@pytest.mark.parametrize("kind", ["empty", "truncated", "missing"])
@pytest.mark.parametrize("command", COMMANDS, ids=lambda command: command.name)
def test_a_bad_input_file_is_one_line_and_exit_2(
    command: Command, kind: str, tmp_path: Path
) -> None:
    if command.name == "import-legacy" and kind == "truncated":
        pytest.skip("a capture cut anywhere is what the thesis's captures are: it imports")
    source = tmp_path / _input_name(command)
    if kind == "empty":
        source.write_bytes(b"")
    elif kind == "truncated":
        _truncated(command, source)
    code, _, stderr, exception = invoke(command.arguments(source, _output(command, tmp_path)))
    assert code == 2, stderr
    assert_one_line_error(stderr, exception, source.name)


@pytest.mark.parametrize(
    "command", [c for c in COMMANDS if c.existing_output is not None], ids=lambda c: c.name
)
def test_an_earlier_output_is_kept_without_force(command: Command, tmp_path: Path) -> None:
    source = tmp_path / _input_name(command)
    command.good(source)
    out = _output(command, tmp_path)
    assert command.existing_output is not None
    earlier = command.existing_output(out)
    earlier.parent.mkdir(parents=True, exist_ok=True)
    earlier.write_text("an earlier run's output\n")
    code, _, stderr, exception = invoke(command.arguments(source, out))
    assert code == 2, stderr
    assert_one_line_error(stderr, exception, earlier.name if earlier != out else out.name)
    assert "--force" in stderr or "another output name" in stderr
    assert earlier.read_text() == "an earlier run's output\n"


def test_recover_says_what_it_could_and_could_not(tmp_path: Path) -> None:
    """recover's own exit codes: 1 nothing recoverable (an empty file), 3 recovered with loss
    (a truncated one), 2 a missing file or an output that exists."""
    empty = tmp_path / "empty.mcap.part"
    empty.write_bytes(b"")
    code, _, stderr, exception = invoke(["recover", str(empty)])
    assert code == 1 and "nothing recovered" in stderr and "empty.mcap.part" in stderr
    assert isinstance(exception, SystemExit) and "Traceback" not in stderr
    good = tmp_path / "good.mcap"
    _recording(good)
    cut = tmp_path / "cut.mcap.part"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    out = str(tmp_path / "rebuilt.mcap")
    code, stdout, stderr, _ = invoke(["recover", str(cut), "-o", out])
    assert code == 3 and "lost" in stdout, stderr
    code, _, stderr, exception = invoke(["recover", str(cut), "-o", out])
    assert code == 2
    assert_one_line_error(stderr, exception, "rebuilt.mcap")
    code, _, _, _ = invoke(["recover", str(cut), "-o", out, "--force"])
    assert code == 3
    code, _, stderr, exception = invoke(["recover", str(tmp_path / "missing.mcap.part")])
    assert code == 2
    assert_one_line_error(stderr, exception, "missing.mcap.part")


def test_force_replaces_an_earlier_export(tmp_path: Path) -> None:
    session = tmp_path / "s.mcap"
    _recording(session)
    out = tmp_path / "csv"
    assert invoke(["export", str(session), "-o", str(out)])[0] == 0
    (out / "laser.csv").write_text("stale\n")
    assert invoke(["export", str(session), "-o", str(out)])[0] == 2
    code, _, stderr, _ = invoke(["export", str(session), "-o", str(out), "--force"])
    assert code == 0, stderr
    assert (out / "laser.csv").read_text().startswith("time_s,")


def test_units_in_brackets_survive_in_messages(tmp_path: Path) -> None:
    bad = tmp_path / "rig.toml"
    bad.write_text("[support]\nmass_support = -1.0\n")
    code, _, stderr, _ = invoke(["simulate", "--config", str(bad), "--out", str(tmp_path / "s")])
    assert code == 2
    assert "Mp [kg], measured" in stderr, stderr


def test_the_help_shows_choices_and_flags_take_no_value() -> None:
    """Options with fixed choices list them (and refuse others before anything runs); the
    choices are the library's own."""
    from typing import get_args

    from rig.commands.identify import Experiment
    from rig.identify.effects.base import EXPERIMENTS
    from rig.identify.measurement import INSTRUMENT_PRESETS

    assert get_args(Experiment) == EXPERIMENTS
    code, stdout, _, _ = invoke(["identify", "--help"])
    assert code == 0 and "free-decay|free-vibration|driven" in stdout
    code, stdout, _, _ = invoke(["simulate", "--help"])
    assert "|".join(INSTRUMENT_PRESETS) in stdout
    force = next(line for line in stdout.splitlines() if "--force" in line)
    assert "<bool>" not in force
    code, _, stderr, _ = invoke(["simulate", "--config", RIG, "--measured", "rigenc-v2"])
    assert code == 2 and "rigenc-v2" in stderr


def test_force_replaces_only_once_the_new_output_is_made(tmp_path: Path) -> None:
    """`--force` with an input that fails leaves the earlier output as it was."""
    good, bad, out = tmp_path / "good.csv", tmp_path / "bad.csv", tmp_path / "s.mcap"
    good.write_text(CSV)
    bad.write_text(CSV.rstrip()[:-3])
    arguments = ["-o", str(out), "--time-col", "t", "--angle-col", "theta"]
    assert invoke(["import", "csv", str(good), *arguments])[0] == 0
    earlier = out.read_bytes()
    assert invoke(["import", "csv", str(bad), *arguments, "--force"])[0] == 2
    assert out.read_bytes() == earlier
    code, _, stderr, _ = invoke(["import", "csv", str(good), *arguments, "--force"])
    assert code == 0, stderr
    assert out.read_bytes() != earlier  # a new session (its own start time)


def test_an_instrument_that_cannot_be_reached_is_one_line() -> None:
    """The rig's generator address without GPIB support (or without the instrument)."""
    code, _, stderr, exception = invoke(["upload", "square:4", "--session",
                                         str(CONFIGS / "session-rig.toml")])
    assert code == 2
    assert_one_line_error(stderr, exception, "GPIB0::9::INSTR")


def test_the_demo_keeps_an_earlier_demo_without_force(tmp_path: Path) -> None:
    (tmp_path / "analysis").mkdir()
    code, _, stderr, exception = invoke(["demo", "--out", str(tmp_path)])
    assert code == 2
    assert_one_line_error(stderr, exception, "analysis")
